"""Shipped hand descriptions (package data): one folder per hand with a URDF and spec.yaml. No code here."""

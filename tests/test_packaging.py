"""The install ships every subpackage, the hands and the CVAE weights (CI tests the installed package)."""

import os
import re

import pytest

import warpgrasp as wg

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def listed_packages() -> set:
    """The package names of pyproject's [tool.setuptools] table (skips outside a source checkout)."""
    pyproject = os.path.join(ROOT, "pyproject.toml")
    if not os.path.isfile(pyproject):
        pytest.skip("not a source checkout")
    return set(re.findall(r'"(warpgrasp(?:\.\w+)*)"', open(pyproject).read().split("[tool.setuptools]", 1)[1]))


def test_every_subpackage_is_listed_in_pyproject():
    listed = listed_packages()
    found = {"warpgrasp." + d for d in os.listdir(os.path.join(ROOT, "warpgrasp"))
             if os.path.isfile(os.path.join(ROOT, "warpgrasp", d, "__init__.py"))}
    assert found <= listed, f"missing from pyproject packages: {sorted(found - listed)}"


def test_every_data_folder_is_listed_in_pyproject():
    """Each hand folder and the weights are listed too, or setuptools warns once per folder on every install."""
    listed = listed_packages()
    hands = os.path.join(ROOT, "hands")
    found = {"warpgrasp.hands." + d for d in os.listdir(hands) if os.path.isdir(os.path.join(hands, d))
             and d != "__pycache__"} | {"warpgrasp.cvae.weights"}
    assert found <= listed, f"missing from pyproject packages: {sorted(found - listed)}"


def test_installed_package_has_hands_and_weights():
    assert len(wg.list_hands()) == 8
    from warpgrasp.cvae import SHIPPED_WEIGHTS

    assert os.path.getsize(SHIPPED_WEIGHTS) > 100_000

"""`warpgrasp show --serve`: the viewer page from a local http.server (127.0.0.1 only, standard library only).

The page is rebuilt when the grasp, report or contact-map file changes (checked on each request); the open page
polls `stamp` every 1.5 s and reloads itself, so re-running `warpgrasp plan` or `validate` updates the view.
"""

from __future__ import annotations

import http.server
import os
import threading

__all__ = ["serve", "LiveServer"]


class LiveServer:
    """A running viewer server. `url`, `stop()`; `serve_forever()` blocks until Ctrl-C / stop()."""

    def __init__(self, build, watched, port: int = 8080, host: str = "127.0.0.1"):
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError("the live viewer serves on the loopback interface only")
        self._build, self._watched = build, [os.fspath(p) for p in watched if p is not None]
        self._lock = threading.Lock()
        self._stamp, self._page, self.error = None, b"", None
        self._refresh()
        outer = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 (http.server API)
                path = self.path.split("?", 1)[0].split("#", 1)[0]
                if path in ("/", "/index.html"):
                    outer._refresh()
                    self._send(200, "text/html; charset=utf-8", outer._page)
                elif path == "/stamp":
                    outer._refresh()
                    self._send(200, "text/plain; charset=utf-8", outer._stamp.encode())
                else:
                    self._send(404, "text/plain; charset=utf-8", b"not found\n")

            def _send(self, code, ctype, body):
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):  # keep the terminal quiet
                pass

        self.httpd = http.server.ThreadingHTTPServer((host, int(port)), Handler)
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self.url = f"http://{host}:{self.port}/"

    def _current_stamp(self) -> str:
        parts = []
        for p in self._watched:
            try:
                st = os.stat(p)
                parts.append(f"{st.st_mtime_ns}:{st.st_size}")
            except OSError:
                parts.append("missing")
        return "|".join(parts)

    def _refresh(self) -> None:
        with self._lock:
            stamp = self._current_stamp()
            if stamp == self._stamp:
                return
            try:
                self._page = self._build(stamp).encode("utf-8")
                self.error = None
            except Exception as e:  # a file mid-write or broken: keep the last good page, say why
                self.error = str(e)
                if not self._page:
                    raise
            self._stamp = stamp

    def serve_forever(self) -> None:
        try:
            self.httpd.serve_forever(poll_interval=0.25)
        finally:
            self.httpd.server_close()

    def start(self) -> "LiveServer":
        """Serve from a background thread (for tests and notebooks)."""
        threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True).start()
        return self

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def serve(hand, obj, grasps_path, top=None, report=None, contact_map=None, port: int = 8080,
          background: bool = False) -> LiveServer:
    """Serve the viewer of the grasp file `grasps_path` on http://127.0.0.1:port/ (port 0: any free port).

    report / contact_map: paths (watched too) or in-memory values. background=True starts a daemon thread and
    returns; otherwise call `.serve_forever()` on the result.
    """
    from ..grasps import Grasps
    from .html import build_page

    def build(stamp):
        grasps = Grasps.load(grasps_path, hand=hand)
        return build_page(hand, obj, grasps, top, report, contact_map, live=True, stamp=stamp)

    watched = [grasps_path] + [p for p in (report, contact_map) if isinstance(p, (str, os.PathLike))]
    server = LiveServer(build, watched, port=port)
    return server.start() if background else server

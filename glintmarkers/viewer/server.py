"""The viewer's web server: the standard library's threading HTTP server, nothing else.

Routes (all on one port):

``GET /``
    The page (``page.html``).
``GET /events``
    A Server-Sent Events stream: one ``frame`` event per displayed frame (the detector's JSON
    result, its stage timings, the rig-setup figures and the session's counters), and a
    ``status`` event every second when nothing new came. Each browser gets the latest frame when
    it is ready for one; the frames it skipped are counted in its events (``skipped_for_you``).
``GET /frame/<seq>.jpg``, ``GET /crop/<seq>.jpg``
    The frame (scaled to the display width) and the pupil region at full resolution, JPEG,
    encoded on first request.
``POST /control/pause``, ``/control/resume``, ``/control/step``
    Playback control; answers with the counters.
``POST /snapshot?seq=N``
    Writes frame N (lossless PNG at full resolution) and its JSON into the snapshot folder.
``GET /stats``
    The counters, as JSON.
"""

from __future__ import annotations

import json
import re
import threading
import time
from collections import deque
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import cv2
import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.fileio import atomic_write_bytes
from glintmarkers.viewer.session import Published, ViewerSession

_IMAGE = re.compile(r"^/(frame|crop)/(\d+)\.jpg$")
#: The pupil inset is sent at most this many pixels wide.
CROP_MAX_PX = 480
JPEG_QUALITY = 80


class ViewerServer(ThreadingHTTPServer):
    """Serves one :class:`ViewerSession` to any number of browsers.

    Raises
    ------
    GlintError
        When the address cannot be bound (the port is in use, the host is not this machine's).
    """

    daemon_threads = True
    allow_reuse_address = True

    def __init__(
        self, session: ViewerSession, host: str = "127.0.0.1", port: int = 8765, *, snapshots: Path, display_width: int = 800
    ):
        self.session = session
        self.snapshots = snapshots
        self.display_width = display_width
        self.page = (resources.files("glintmarkers.viewer") / "page.html").read_bytes()
        self.stopping = threading.Event()
        self.clients = 0
        self._clients_lock = threading.Lock()
        self._encoding: deque[float] = deque(maxlen=60)
        try:
            super().__init__((host, port), ViewerHandler)
        except OSError as error:
            reason = (
                "port in use (another viewer? choose one with --port)" if error.errno == 98 else (error.strerror or str(error))
            )
            raise GlintError(f"{host}:{port}: cannot serve the viewer: {reason}") from None

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{'localhost' if host in ('127.0.0.1', '::1') else host}:{port}/"

    def shutdown(self) -> None:
        self.stopping.set()
        super().shutdown()

    def counters(self) -> dict:
        encode_ms = round(1000.0 * sum(self._encoding) / len(self._encoding), 2) if self._encoding else None
        return {**self.session.stats(), "browsers": self.clients, "encode_ms": encode_ms}

    def image(self, frame: Published, kind: str) -> bytes | None:
        """The JPEG of ``frame`` (``frame``: scaled to the display width; ``crop``: the pupil region)."""
        rect = frame.event["crop"]
        with frame.lock:
            if kind not in frame.images:
                start = time.perf_counter()
                grey = frame.grey
                if kind == "crop":
                    if rect is None:
                        return None
                    x0, y0, x1, y1 = rect
                    grey = grey[y0:y1, x0:x1]
                    limit = CROP_MAX_PX
                else:
                    limit = self.display_width
                grey = shrink(grey, limit)
                ok, data = cv2.imencode(".jpg", grey, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
                frame.images[kind] = data.tobytes() if ok else b""
                self._encoding.append(time.perf_counter() - start)
            return frame.images[kind] or None

    def snapshot(self, frame: Published) -> dict:
        """Write ``frame`` as ``frame-<index>-<seq>.png`` (full resolution) and ``.json`` into the snapshot folder."""
        self.snapshots.mkdir(parents=True, exist_ok=True)
        stem = self.snapshots / f"frame-{frame.result.index:06d}-{frame.seq}"
        ok, png = cv2.imencode(".png", frame.grey)
        if not ok:
            raise GlintError(f"{stem}.png: cannot encode the frame")
        png_path = atomic_write_bytes(stem.with_suffix(".png"), png.tobytes())
        json_path = atomic_write_bytes(stem.with_suffix(".json"), json.dumps(frame.event, indent=1).encode("utf-8"))
        return {"png": str(png_path), "json": str(json_path)}


def shrink(grey: np.ndarray, width: int) -> np.ndarray:
    """``grey`` at most ``width`` wide: box-filtered halvings (OpenCV's fast path), then one area resize."""
    while grey.shape[1] >= 2 * width:
        grey = cv2.resize(grey, (grey.shape[1] // 2, grey.shape[0] // 2), interpolation=cv2.INTER_AREA)
    if grey.shape[1] > width:
        scale = width / grey.shape[1]
        grey = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return grey


class ViewerHandler(BaseHTTPRequestHandler):
    server: ViewerServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args) -> None:  # quiet: the terminal shows the viewer's own lines
        return

    def do_GET(self) -> None:
        url = urlparse(self.path)
        if url.path in ("/", "/index.html"):
            self._send(HTTPStatus.OK, "text/html; charset=utf-8", self.server.page)
        elif url.path == "/events":
            self._events()
        elif url.path == "/stats":
            self._json(self.server.counters())
        elif match := _IMAGE.match(url.path):
            frame = self.server.session.frame(int(match.group(2)))
            data = None if frame is None else self.server.image(frame, match.group(1))
            if data is None:
                self._send(HTTPStatus.NOT_FOUND, "text/plain", b"frame gone")
            else:
                self._send(HTTPStatus.OK, "image/jpeg", data, cache=True)
        else:
            self._send(HTTPStatus.NOT_FOUND, "text/plain", b"not found")

    def do_POST(self) -> None:
        url = urlparse(self.path)
        session = self.server.session
        actions = {"/control/pause": session.pause, "/control/resume": session.resume, "/control/step": session.step}
        if url.path in actions:
            actions[url.path]()
            self._json(self.server.counters())
        elif url.path == "/snapshot":
            seq = parse_qs(url.query).get("seq", [""])[0]
            frame = session.frame(int(seq)) if seq.isdigit() else session.latest()
            if frame is None:
                self._json({"error": "that frame is no longer kept"}, HTTPStatus.NOT_FOUND)
                return
            try:
                self._json(self.server.snapshot(frame))
            except (GlintError, OSError) as error:
                self._json({"error": str(error)}, HTTPStatus.INTERNAL_SERVER_ERROR)
        else:
            self._send(HTTPStatus.NOT_FOUND, "text/plain", b"not found")

    def _events(self) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        server, session = self.server, self.server.session
        with server._clients_lock:
            server.clients += 1
        last = 0
        skipped = 0
        try:
            while not server.stopping.is_set():
                frame = session.wait_newer(last, timeout=1.0)
                if frame is None:
                    self._event("status", {"stats": server.counters()})
                    continue
                if last:
                    skipped += frame.seq - last - 1
                last = frame.seq
                self._event("frame", {**frame.event, "stats": server.counters(), "skipped_for_you": skipped})
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            pass  # the browser went away
        finally:
            with server._clients_lock:
                server.clients -= 1

    def _event(self, name: str, data: dict) -> None:
        self.wfile.write(f"event: {name}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n".encode())
        self.wfile.flush()

    def _json(self, data: dict, status: HTTPStatus = HTTPStatus.OK) -> None:
        self._send(status, "application/json", json.dumps(data).encode("utf-8"))

    def _send(self, status: HTTPStatus, kind: str, body: bytes, *, cache: bool = False) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "max-age=60" if cache else "no-store")
        self.end_headers()
        self.wfile.write(body)

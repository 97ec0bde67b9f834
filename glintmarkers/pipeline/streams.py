"""Live result streams for other programs: a Lab Streaming Layer outlet and a local JSON-lines socket.

Both carry exactly the records the JSONL sink writes (``FrameResult.to_dict()``, compact JSON),
one per frame, so one parser reads a file, the socket and the LSL stream alike.

* :class:`LslSink` — an LSL outlet (``pylsl``, ``pip install "glintmarkers[lsl]"``): one string
  channel, one sample per frame, stamped with the source's timestamps moved onto the LSL clock
  (the first frame is stamped "now"; later frames keep the camera's own spacing), so LabRecorder
  aligns the results with the other streams of a study.
* :class:`SocketSink` — a TCP server on the loopback interface: every client that connects
  receives one JSON line per frame from then on (for Unity, a browser bridge, a script:
  ``examples/socket_client.py``). A client that falls behind loses frames rather than slowing
  the detector; the count is kept.
"""

from __future__ import annotations

import contextlib
import json
import queue
import socket
import threading

import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.pipeline.results import FrameResult
from glintmarkers.pipeline.sinks import Sink

LSL_STREAM_TYPE = "GlintMarkers"


def result_line(result: FrameResult) -> str:
    """The compact JSON of one frame, as the JSONL sink writes it (without the newline)."""
    return json.dumps(result.to_dict(), separators=(",", ":"))


class LslSink(Sink):
    """A Lab Streaming Layer outlet of per-frame results (one string channel of JSON).

    Parameters
    ----------
    name : str
        The stream's name (what LabRecorder lists).
    fps : float
        The nominal rate (the source's frame rate).
    source_id : str or None
        A stable ID so recorders reconnect after a restart (default: from the name).
    """

    def __init__(self, name: str = "GlintMarkers", fps: float = 15.0, source_id: str | None = None):
        try:
            import pylsl
        except ImportError:
            raise GlintError('LSL output needs pylsl: pip install "glintmarkers[lsl]"') from None
        except RuntimeError as error:  # pylsl without a loadable liblsl
            raise GlintError(f"LSL output: {error}") from None
        self._pylsl = pylsl
        info = pylsl.StreamInfo(name, LSL_STREAM_TYPE, 1, fps, pylsl.cf_string, source_id or f"glintmarkers-{name}")
        desc = info.desc()
        desc.append_child_value("format", "glintmarkers FrameResult JSON, one record per frame (docs/pipeline.md)")
        desc.append_child_value("timestamps", "source time moved onto the LSL clock at the first frame")
        self.outlet = pylsl.StreamOutlet(info)
        self._offset: float | None = None

    def write(self, result: FrameResult, frame: np.ndarray | None) -> None:
        if self._offset is None:
            self._offset = self._pylsl.local_clock() - result.t
        self.outlet.push_sample([result_line(result)], result.t + self._offset)

    def close(self) -> None:
        self.outlet = None


class SocketSink(Sink):
    """Serves the results as JSON lines to every TCP client connected to ``host:port``.

    ``port=0`` picks a free port (read :attr:`port`). Each client has a queue of ``backlog``
    lines; when it is full the oldest waiting line is dropped (:attr:`dropped` counts them).
    """

    def __init__(self, port: int = 8766, host: str = "127.0.0.1", *, backlog: int = 64):
        self._server = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._server.bind((host, port))
        except OSError as error:
            self._server.close()
            raise GlintError(f"{host}:{port}: cannot listen for result clients ({error.strerror or error})") from None
        self._server.listen()
        self.host, self.port = host, self._server.getsockname()[1]
        self._backlog = backlog
        self._clients: list[queue.Queue[str | None]] = []
        self._lock = threading.Lock()
        self.dropped = 0
        self._senders: list[threading.Thread] = []
        self._accepting = threading.Thread(target=self._accept, name="glintmarkers-socket", daemon=True)
        self._accepting.start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self._server.accept()
            except OSError:
                return  # closed
            lines: queue.Queue[str | None] = queue.Queue(self._backlog)
            with self._lock:
                self._clients.append(lines)
            sender = threading.Thread(target=self._serve, args=(conn, lines), daemon=True)
            self._senders.append(sender)
            sender.start()

    def _serve(self, conn: socket.socket, lines: queue.Queue[str | None]) -> None:
        with conn:
            while (line := lines.get()) is not None:
                try:
                    conn.sendall(line.encode("utf-8"))
                except OSError:
                    break  # the client went away
        with self._lock, contextlib.suppress(ValueError):
            self._clients.remove(lines)

    @property
    def clients(self) -> int:
        with self._lock:
            return len(self._clients)

    def write(self, result: FrameResult, frame: np.ndarray | None) -> None:
        line = result_line(result) + "\n"
        with self._lock:
            clients = list(self._clients)
        for lines in clients:
            self._offer(lines, line)

    def _offer(self, lines: queue.Queue[str | None], item: str | None) -> None:
        while True:
            try:
                lines.put_nowait(item)
                return
            except queue.Full:
                with contextlib.suppress(queue.Empty):
                    lines.get_nowait()
                    self.dropped += 1

    def close(self) -> None:
        self._server.close()
        with self._lock:
            clients = list(self._clients)
        for lines in clients:
            self._offer(lines, None)  # each client's thread sends what is queued, then closes
        for sender in self._senders:
            sender.join(timeout=2.0)

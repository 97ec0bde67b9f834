"""A fork server for the tests that stop and kill commands.

Starting a command costs seconds (Python, numpy, OpenCV, build123d); killing hundreds of them
must not. The server imports the toolkit once, then forks one child per command, which runs
the real command-line entry point (``glint-design`` or ``glint-markers``: the same handlers,
signal handling and file writes) in its own process, ready in milliseconds. The test sends the
child signals itself (``os.kill``) and asks the server for the exit status.

>>> ForkServer.__name__
'ForkServer'
"""

from __future__ import annotations

import faulthandler
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


#: What a server imports before it forks: the runtime and the designer's light commands...
LIGHT = (
    "glintdesign.cli",
    "glintdesign.commands.export",
    "glintdesign.commands.library",
    "glintdesign.export.pdf",
    "glintdesign.export.svg",
    "glintmarkers.cli",
    "glintmarkers.commands.run",
    "glintmarkers.commands.simulate",
    "glintmarkers.pipeline.detector",
    "glintmarkers.pipeline.runner",
    "glintmarkers.sim.output",
)
#: ... and, for housings, build123d (a large process: forking it costs more, so only when needed).
HEAVY = (*LIGHT, "glintdesign.commands.housing", "glintdesign.housing.build", "glintdesign.housing.export")


class ForkServer:
    """A server process; :meth:`start` a command, signal its pid, :meth:`wait` for its exit code.

    ``modules`` are imported once, before any fork (:data:`LIGHT` or :data:`HEAVY`). Requests
    are serialised, so several threads may run commands through one server at once (a ``wait``
    only blocks while its child finishes).
    """

    def __init__(self, modules: tuple[str, ...] = LIGHT) -> None:
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))
        self.process = subprocess.Popen(
            [sys.executable, "-u", __file__, *modules], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env
        )
        self._lock = threading.Lock()

    def _ask(self, request: dict) -> dict:
        with self._lock:
            self.process.stdin.write(json.dumps(request) + "\n")
            self.process.stdin.flush()
            line = self.process.stdout.readline()
        if not line:
            raise RuntimeError("the fork server died")
        return json.loads(line)

    def ready(self) -> ForkServer:
        """Wait until the server has imported its modules (the first request would wait otherwise)."""
        assert self._ask({"op": "ping"}) == {"ok": True}
        return self

    def start(self, cli: str, argv: list[str], cwd: Path, stderr: Path, *, memory_limit: int | None = None) -> int:
        """Fork a child running ``cli`` (``"design"`` or ``"markers"``) with ``argv`` in ``cwd``; its pid.

        ``memory_limit`` caps how much address space the child may add to what it inherits
        (bytes): an allocation beyond it fails with ``MemoryError`` instead of exhausting the
        machine.
        """
        request = {"op": "start", "cli": cli, "argv": argv, "cwd": str(cwd), "stderr": str(stderr), "memory": memory_limit}
        return self._ask(request)["pid"]

    def run(self, cli: str, argv: list[str], cwd: Path, stderr: Path, **options) -> int:
        """Run a command to its end; its exit code."""
        return self.wait(self.start(cli, argv, cwd, stderr, **options))

    def wait(self, pid: int) -> int:
        """The child's exit code: its return code, or −N when signal N killed it."""
        return self._ask({"op": "wait", "pid": pid})["code"]

    def close(self) -> None:
        self.process.stdin.close()
        self.process.kill()  # a graceful exit of a process holding OpenCASCADE takes seconds
        self.process.wait(timeout=30)


def _serve(modules: list[str]) -> None:
    import importlib

    for module in modules:  # the handlers import these lazily; import them once, here
        importlib.import_module(module)
    import glintdesign.cli
    import glintmarkers.cli

    mains = {"design": glintdesign.cli.main, "markers": glintmarkers.cli.main}
    for line in sys.stdin:
        request = json.loads(line)
        if request["op"] == "ping":
            reply = {"ok": True}
        elif request["op"] == "start":
            pid = os.fork()
            if pid == 0:
                _child(mains[request["cli"]], request)
            reply = {"pid": pid}
        else:
            _, status = os.waitpid(request["pid"], 0)
            reply = {"code": os.waitstatus_to_exitcode(status)}
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()


def _child(main, request: dict) -> None:
    code = 70
    try:
        if request.get("memory"):
            import resource

            inherited = int(Path("/proc/self/statm").read_text().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            resource.setrlimit(resource.RLIMIT_AS, (inherited + request["memory"], inherited + request["memory"]))
        os.chdir(request["cwd"])
        null = os.open(os.devnull, os.O_RDWR)
        err = os.open(request["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(null, 0)
        os.dup2(null, 1)
        os.dup2(err, 2)
        sys.stdin = open(os.devnull)
        sys.stdout = open(os.devnull, "w")
        sys.stderr = open(2, "w", closefd=False)
        faulthandler.enable(sys.stderr)  # a native crash prints every thread's stack to the trial's stderr
        code = main(request["argv"])
    except BaseException:
        import traceback

        traceback.print_exc()
    finally:
        sys.stderr.flush()
        os._exit(code)


if __name__ == "__main__":
    _serve(sys.argv[1:])

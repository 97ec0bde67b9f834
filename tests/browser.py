"""Headless Chromium for tests and benchmarks, driven through ChromeDriver's W3C WebDriver HTTP API.

No client library: WebDriver is JSON over HTTP, so the standard library's ``urllib`` drives
Debian's ``chromium`` + ``chromium-driver`` (``.ci/run`` installs both). :func:`browser_available`
says whether they are installed; :class:`Browser` is a context manager with the few calls the
viewer's tests need (open a page, run a script, take a screenshot).
"""

from __future__ import annotations

import base64
import json
import shutil
import socket
import subprocess
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: Chromium as this machine runs it: headless, no sandbox (root), no background traffic (no network).
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
)


def browser_available() -> bool:
    return Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Browser:
    """One headless Chromium session (``with Browser() as b: b.open(url); b.script("return 1")``)."""

    def __init__(self, width: int = 1400, height: int = 1000, timeout_s: float = 30.0):
        self.size = (width, height)
        self.timeout_s = timeout_s
        self.port = free_port()
        self.profile = tempfile.mkdtemp(prefix="glintmarkers-chromium-")
        self.driver = subprocess.Popen(
            [CHROMEDRIVER, f"--port={self.port}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        self.session = None

    def __enter__(self) -> Browser:
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                if self._call("GET", "/status")["ready"]:
                    break
            except (urllib.error.URLError, ConnectionError):
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("chromedriver did not start")
            time.sleep(0.1)
        args = [*FLAGS, f"--user-data-dir={self.profile}", f"--window-size={self.size[0]},{self.size[1]}"]
        capabilities = {"browserName": "chrome", "goog:chromeOptions": {"binary": CHROMIUM, "args": args}}
        self.session = self._call("POST", "/session", {"capabilities": {"alwaysMatch": capabilities}})["sessionId"]
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self.session is not None:
                self._call("DELETE", f"/session/{self.session}")
        finally:
            self.driver.terminate()
            self.driver.wait(10)
            shutil.rmtree(self.profile, ignore_errors=True)

    def _call(self, method: str, path: str, body: dict | None = None):
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(f"http://127.0.0.1:{self.port}{path}", data=data, method=method)
        request.add_header("Content-Type", "application/json")
        try:
            with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
                return json.loads(response.read())["value"]
        except urllib.error.HTTPError as error:
            raise RuntimeError(f"webdriver {method} {path}: {error.read().decode(errors='replace')[:500]}") from None

    def open(self, url: str) -> None:
        self._call("POST", f"/session/{self.session}/url", {"url": url})

    def script(self, source: str, *args):
        """Run JavaScript in the page (``return`` gives the value back)."""
        return self._call("POST", f"/session/{self.session}/execute/sync", {"script": source, "args": list(args)})

    def screenshot(self, path: Path) -> Path:
        path.write_bytes(base64.b64decode(self._call("GET", f"/session/{self.session}/screenshot")))
        return path

    def wait_for(self, source: str, timeout_s: float = 30.0, poll_s: float = 0.1):
        """Poll a script until it returns something truthy; returns that."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = self.script(source)
            if value:
                return value
            time.sleep(poll_s)
        raise TimeoutError(f"page never satisfied: {source}")

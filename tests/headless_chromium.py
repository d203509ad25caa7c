"""A page opened in a real headless Chromium, driven through the DevTools protocol.

:func:`open_page` starts Debian's ``chromium`` with a fresh profile and a DevTools port on
the loopback interface, loads a URL, waits for the load and for the page to settle, and
returns what a test needs: every console error and uncaught exception, every network request
the page made, the rendered DOM's text, the result of JavaScript probes and a PNG
screenshot.  Used by ``tests/test_html_report.py``.
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import websocket

__all__ = ["PageVisit", "chromium_binary", "open_page"]

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--remote-debugging-address=127.0.0.1", "--remote-debugging-port=0",
         "--window-size=1400,1800", "--hide-scrollbars")


@dataclass
class PageVisit:
    """What a page did while it loaded and settled."""

    errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    text: str = ""
    probes: dict[str, object] = field(default_factory=dict)
    screenshot: bytes = b""


def chromium_binary() -> str | None:
    """The Chromium on PATH (Debian's ``chromium``), or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def open_page(url: str, probes: dict[str, str], settle: float = 1.0,
              timeout: float = 60.0) -> PageVisit:
    """Load ``url`` in headless Chromium and report on it.

    Parameters
    ----------
    url : str
        A ``file://`` URL.
    probes : dict
        Name -> a JavaScript expression evaluated once the page settled (JSON result).
    settle : float
        Seconds to wait after the load event (for scripts that draw after it).
    timeout : float
        Seconds allowed for the start and the load.

    Returns
    -------
    PageVisit
    """
    binary = chromium_binary()
    assert binary is not None, "no chromium on PATH"
    profile = Path(tempfile.mkdtemp(prefix="chromium-profile-"))
    process = subprocess.Popen([binary, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port = _devtools_port(profile, process, timeout)
        socket = websocket.create_connection(_page_socket(port, timeout), timeout=timeout,
                                             suppress_origin=True)
        try:
            return _visit(_Session(socket), url, probes, settle, timeout)
        finally:
            socket.close()
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        shutil.rmtree(profile, ignore_errors=True)


def _devtools_port(profile: Path, process: subprocess.Popen, timeout: float) -> int:
    """The port Chromium chose, from the ``DevToolsActivePort`` file of its profile."""
    deadline = time.monotonic() + timeout
    marker = profile / "DevToolsActivePort"
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"chromium exited with status {process.returncode}")
        if marker.exists():
            lines = marker.read_text().split()
            if lines:
                return int(lines[0])
        time.sleep(0.05)
    raise TimeoutError("chromium did not open its DevTools port")


def _page_socket(port: int, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as reply:
            pages = [t for t in json.load(reply) if t.get("type") == "page"]
        if pages:
            return pages[0]["webSocketDebuggerUrl"]
        time.sleep(0.05)
    raise TimeoutError("chromium shows no page")


class _Session:
    """Commands and events on one DevTools connection."""

    def __init__(self, socket: websocket.WebSocket) -> None:
        self.socket = socket
        self.next_id = 0
        self.events: list[dict] = []

    def call(self, method: str, **params: object) -> dict:
        self.next_id += 1
        self.socket.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.socket.recv())
            if message.get("id") == self.next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            if "method" in message:
                self.events.append(message)

    def wait_for(self, method: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not any(e["method"] == method for e in self.events):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {method} within {timeout} s")
            self.socket.settimeout(max(0.1, deadline - time.monotonic()))
            message = json.loads(self.socket.recv())
            if "method" in message:
                self.events.append(message)

    def drain(self, seconds: float) -> None:
        """Collect the events that come within ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.socket.settimeout(max(0.05, deadline - time.monotonic()))
            try:
                message = json.loads(self.socket.recv())
            except websocket.WebSocketTimeoutException:
                break
            if "method" in message:
                self.events.append(message)


def _visit(session: _Session, url: str, probes: dict[str, str], settle: float,
           timeout: float) -> PageVisit:
    for domain in ("Page", "Runtime", "Log", "Network"):
        session.call(f"{domain}.enable")
    session.events.clear()
    session.call("Page.navigate", url=url)
    session.wait_for("Page.loadEventFired", timeout)
    session.drain(settle)
    visit = PageVisit()
    for name, expression in probes.items():
        reply = session.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in reply:
            raise RuntimeError(f"probe {name}: {reply['exceptionDetails']}")
        visit.probes[name] = reply["result"].get("value")
    visit.text = session.call("Runtime.evaluate", expression="document.body.innerText",
                              returnByValue=True)["result"]["value"]
    shot = session.call("Page.captureScreenshot", format="png")
    visit.screenshot = base64.b64decode(shot["data"])
    session.drain(0.2)
    for event in session.events:
        method, params = event["method"], event.get("params", {})
        if method == "Runtime.exceptionThrown":
            details = params["exceptionDetails"]
            visit.errors.append(details.get("exception", {}).get("description")
                                or details.get("text", "exception"))
        elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            visit.errors.append(" ".join(str(a.get("value", a.get("description", "")))
                                         for a in params.get("args", [])))
        elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
            visit.errors.append(params["entry"].get("text", ""))
        elif method == "Network.requestWillBeSent":
            visit.requests.append(params["request"]["url"])
    return visit

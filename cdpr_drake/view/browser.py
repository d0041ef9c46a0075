"""Headless Chromium over the DevTools protocol: open a replay.html from disk, screenshot it.

Used by ``cdpr-drake replay --screenshot`` (the README's picture of the 3-D replay) and by
the browser test. It needs a Chromium (Debian's ``chromium``; ``.ci/run`` installs it) and
the ``websocket-client`` package of the test extra (``pip install -e .[test]``).

Chromium runs with its own empty profile in a temporary folder, no network of its own
(background networking, sync, component updates and QUIC off), and WebGL on the CPU through
SwiftShader. The page's DevTools websocket is on 127.0.0.1 only.
"""

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Optional

__all__ = ["CHROMIUM_NAMES", "CHROMIUM_FLAGS", "BrowserError", "find_chromium",
           "HeadlessChromium", "REPLAY_READY", "open_replay", "seek_expression",
           "screenshot_replay"]

#: Executables tried in turn (after the ``CDPR_CHROMIUM`` environment variable).
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

#: Flags every run gets. --no-sandbox: CI and these machines run as root.
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync",
                  "--enable-unsafe-swiftshader", "--hide-scrollbars", "--mute-audio")

#: True once a replay.html page has its WebGL canvas and its animation loaded.
REPLAY_READY = ("typeof viewer !== 'undefined' && viewer.renderer !== undefined && "
                "document.querySelector('canvas') !== null && "
                "viewer.renderer.getContext() !== null && viewer.animator.duration > 0")


class BrowserError(RuntimeError):
    """Chromium could not be started or driven; the message says why and what to do."""


def find_chromium() -> Optional[str]:
    """The Chromium executable: ``$CDPR_CHROMIUM`` if set, else the first of
    :data:`CHROMIUM_NAMES` on PATH; None when there is none."""
    env = os.environ.get("CDPR_CHROMIUM")
    if env:
        return env if os.path.isfile(env) else shutil.which(env)
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


class HeadlessChromium:
    """One headless Chromium with one page, as a context manager::

        with HeadlessChromium(size=(960, 720)) as browser:
            browser.open(Path("replay.html").resolve().as_uri())
            browser.wait_for(REPLAY_READY)
            png = browser.screenshot()

    ``size``: the page's viewport in CSS pixels (device scale 1, so the PNG has that size).
    ``timeout``: seconds for the start, a page load and each :meth:`wait_for`.
    """

    def __init__(self, executable: Optional[str] = None, size=(960, 720), timeout: float = 30.0):
        self.executable = executable or find_chromium()
        if self.executable is None:
            raise BrowserError("no Chromium found: install it (apt-get install chromium) or "
                               "set CDPR_CHROMIUM to its executable")
        self.size = (int(size[0]), int(size[1]))
        self.timeout = float(timeout)
        self._process = None
        self._socket = None
        self._profile = None
        self._next_id = 0

    # -- process -----------------------------------------------------------------
    def __enter__(self):
        try:
            import websocket
        except ImportError:
            raise BrowserError("driving Chromium needs the websocket-client package of the test "
                               "extra: pip install -e '.[test]'") from None
        self._profile = tempfile.mkdtemp(prefix="cdpr-chromium-")
        log = open(os.path.join(self._profile, "chromium.log"), "wb")
        args = [self.executable, *CHROMIUM_FLAGS, f"--user-data-dir={self._profile}",
                "--remote-debugging-address=127.0.0.1", "--remote-debugging-port=0",
                f"--window-size={self.size[0]},{self.size[1]}", "about:blank"]
        try:
            self._process = subprocess.Popen(args, stdin=subprocess.DEVNULL,
                                             stdout=subprocess.DEVNULL, stderr=log)
        finally:
            log.close()
        try:
            port = self._devtools_port()
            url = self._page_socket_url(port)
            self._socket = websocket.create_connection(url, timeout=self.timeout,
                                                       suppress_origin=True)
            self.call("Page.enable")
            self.call("Runtime.enable")
            self.call("Emulation.setDeviceMetricsOverride", width=self.size[0],
                      height=self.size[1], deviceScaleFactor=1, mobile=False)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc):
        if self._socket is not None:
            try:
                self._socket.close()
            except Exception:  # noqa: BLE001 -- closing what may be gone already
                pass
            self._socket = None
        if self._process is not None:
            self._process.terminate()
            try:
                self._process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait(timeout=10)
            self._process = None
        if self._profile is not None:
            shutil.rmtree(self._profile, ignore_errors=True)
            self._profile = None
        return False

    def _log_tail(self) -> str:
        try:
            with open(os.path.join(self._profile, "chromium.log"), "rb") as f:
                lines = f.read().decode(errors="replace").strip().splitlines()
            return "; its last output: " + " | ".join(lines[-3:]) if lines else ""
        except OSError:
            return ""

    def _devtools_port(self) -> int:
        marker = os.path.join(self._profile, "DevToolsActivePort")
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            if self._process.poll() is not None:
                raise BrowserError(f"{self.executable} exited with code {self._process.returncode} "
                                   f"at start{self._log_tail()}")
            try:
                with open(marker) as f:
                    first = f.readline().strip()
                if first:
                    return int(first)
            except (OSError, ValueError):
                pass
            time.sleep(0.05)
        raise BrowserError(f"{self.executable} did not open its DevTools port within "
                           f"{self.timeout:g} s{self._log_tail()}")

    def _page_socket_url(self, port) -> str:
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list",
                                        timeout=self.timeout) as response:
                targets = json.load(response)
            pages = [t for t in targets if t.get("type") == "page"]
            if pages:
                return pages[0]["webSocketDebuggerUrl"]
            time.sleep(0.05)
        raise BrowserError(f"Chromium on port {port} opened no page within {self.timeout:g} s")

    # -- protocol ----------------------------------------------------------------
    def call(self, method: str, **params) -> dict:
        """One DevTools command; returns its result (events in between are dropped)."""
        self._next_id += 1
        ident = self._next_id
        self._socket.send(json.dumps({"id": ident, "method": method, "params": params}))
        while True:
            message = json.loads(self._socket.recv())
            if message.get("id") != ident:
                continue
            if "error" in message:
                raise BrowserError(f"DevTools {method} failed: {message['error']}")
            return message.get("result", {})

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (promises awaited)."""
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                           awaitPromise=True)
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            text = details.get("exception", {}).get("description") or details.get("text")
            raise BrowserError(f"JavaScript error in the page: {text}")
        return result.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: Optional[float] = None, poll: float = 0.05):
        """Wait until ``expression`` is truthy in the page; returns its value."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise BrowserError(f"the page did not reach `{expression}` within "
                                   f"{self.timeout if timeout is None else timeout:g} s")
            time.sleep(poll)

    def open(self, url: str) -> None:
        """Load ``url`` and wait until the document has loaded."""
        self.call("Page.navigate", url=url)
        self.wait_for("document.readyState === 'complete'")

    def next_frame(self) -> None:
        """Wait until the page has drawn two more animation frames."""
        self.evaluate("new Promise(done => requestAnimationFrame(() => "
                      "requestAnimationFrame(() => done(true))))")

    def screenshot(self) -> bytes:
        """The viewport as PNG bytes."""
        data = self.call("Page.captureScreenshot", format="png")["data"]
        return base64.b64decode(data)


def open_replay(browser: HeadlessChromium, html_path) -> None:
    """Open a replay.html from disk in ``browser`` and wait for its canvas and animation."""
    path = Path(html_path).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"{html_path}: no such replay file; `cdpr-drake simulate` "
                                f"writes replay.html into its output folder")
    browser.open(path.as_uri())
    browser.wait_for(REPLAY_READY)


def seek_expression(time_s: float) -> str:
    """JavaScript that pauses a replay's animation at ``time_s`` [s] from its start."""
    return (f"(viewer.animator.pause(), viewer.animator.seek({float(time_s)!r}), "
            f"viewer.set_dirty(), true)")


def screenshot_replay(html_path, png_path, at_time: Optional[float] = 0.0, size=(960, 720),
                      hide_controls: bool = True) -> str:
    """Screenshot ``html_path`` in headless Chromium into ``png_path``: the animation paused
    at ``at_time`` [s] (None: where it has played to), Meshcat's control panel hidden
    unless ``hide_controls`` is False. Returns ``png_path``."""
    with HeadlessChromium(size=size) as browser:
        open_replay(browser, html_path)
        if hide_controls:
            browser.evaluate("document.querySelectorAll('.dg.main').forEach("
                             "e => e.style.display = 'none'), true")
        if at_time is not None:
            browser.evaluate(seek_expression(at_time))
        browser.next_frame()
        png = browser.screenshot()
    from cdpr_drake.sim.run_folder import atomic_write

    os.makedirs(os.path.dirname(os.path.abspath(png_path)), exist_ok=True)
    return atomic_write(png_path, lambda f: f.write(png), binary=True)

"""Headless Chromium through Selenium WebDriver: open a replay.html from disk, screenshot it.

Used by ``cdpr-drake replay --screenshot`` (the README's picture of the 3-D replay) and by
the browser test. It needs a Chromium and its ChromeDriver (Debian's ``chromium`` and
``chromium-driver``; ``.ci/run`` installs them) and the ``selenium`` package (a dependency).
The driver is the one installed, never one Selenium would download: both paths are given.

Chromium runs with a temporary profile that ChromeDriver makes and removes, no network of its
own (background networking, sync, component updates and QUIC off), and WebGL on the CPU
through SwiftShader. ChromeDriver listens on 127.0.0.1 only.
"""

import os
import shutil
import tempfile
from pathlib import Path
from typing import Optional

__all__ = ["CHROMIUM_NAMES", "CHROMEDRIVER_NAMES", "CHROMIUM_FLAGS", "BrowserError",
           "find_chromium", "find_chromedriver", "HeadlessChromium", "REPLAY_READY",
           "open_replay", "seek_expression", "screenshot_replay"]

#: Executables tried in turn (after the ``CDPR_CHROMIUM`` environment variable).
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

#: Driver executables tried in turn (after the ``CDPR_CHROMEDRIVER`` environment variable).
CHROMEDRIVER_NAMES = ("chromedriver", "/usr/lib/chromium/chromedriver")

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


def _find(variable, names) -> Optional[str]:
    env = os.environ.get(variable)
    if env:
        return env if os.path.isfile(env) else shutil.which(env)
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    return None


def find_chromium() -> Optional[str]:
    """The Chromium executable: ``$CDPR_CHROMIUM`` if set, else the first of
    :data:`CHROMIUM_NAMES` on PATH; None when there is none."""
    return _find("CDPR_CHROMIUM", CHROMIUM_NAMES)


def find_chromedriver() -> Optional[str]:
    """The ChromeDriver executable: ``$CDPR_CHROMEDRIVER`` if set, else the first of
    :data:`CHROMEDRIVER_NAMES` found; None when there is none."""
    return _find("CDPR_CHROMEDRIVER", CHROMEDRIVER_NAMES)


class HeadlessChromium:
    """One headless Chromium with one page, driven by Selenium, as a context manager::

        with HeadlessChromium(size=(960, 720)) as browser:
            browser.open(Path("replay.html").resolve().as_uri())
            browser.wait_for(REPLAY_READY)
            png = browser.screenshot()

    ``size``: the page's viewport in CSS pixels (device scale 1, so the PNG has that size).
    ``timeout``: seconds for the start, a page load, a script and each :meth:`wait_for`.
    """

    def __init__(self, executable: Optional[str] = None, size=(960, 720), timeout: float = 30.0,
                 driver: Optional[str] = None):
        self.executable = executable or find_chromium()
        if self.executable is None:
            raise BrowserError("no Chromium found: install it (apt-get install chromium) or "
                               "set CDPR_CHROMIUM to its executable")
        self.driver_executable = driver or find_chromedriver()
        if self.driver_executable is None:
            raise BrowserError("no ChromeDriver found: install it (apt-get install "
                               "chromium-driver) or set CDPR_CHROMEDRIVER to its executable")
        self.size = (int(size[0]), int(size[1]))
        self.timeout = float(timeout)
        self._driver = None
        self._log_dir = None

    def __enter__(self):
        try:
            from selenium import webdriver
            from selenium.common.exceptions import WebDriverException
            from selenium.webdriver.chrome.service import Service
        except ImportError:
            raise BrowserError("driving Chromium needs the selenium package: "
                               "pip install -e .") from None
        options = webdriver.ChromeOptions()
        options.binary_location = self.executable
        for flag in (*CHROMIUM_FLAGS, f"--window-size={self.size[0]},{self.size[1]}"):
            options.add_argument(flag)
        self._log_dir = tempfile.mkdtemp(prefix="cdpr-chromedriver-")
        service = Service(executable_path=self.driver_executable,
                          log_output=os.path.join(self._log_dir, "chromedriver.log"),
                          service_args=["--allowed-ips=127.0.0.1"])
        try:
            self._driver = webdriver.Chrome(service=service, options=options)
            for set_timeout in (self._driver.set_page_load_timeout,
                                self._driver.set_script_timeout):
                set_timeout(self.timeout)
            self._driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", {
                "width": self.size[0], "height": self.size[1], "deviceScaleFactor": 1,
                "mobile": False})
        except WebDriverException as e:
            self.__exit__(None, None, None)
            raise BrowserError(f"{self.driver_executable} could not start {self.executable}: "
                               f"{_first_line(e)}") from None
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc):
        if self._driver is not None:
            try:
                self._driver.quit()
            except Exception:  # noqa: BLE001 -- quitting what may be gone already
                pass
            self._driver = None
        if self._log_dir is not None:
            shutil.rmtree(self._log_dir, ignore_errors=True)
            self._log_dir = None
        return False

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (a promise is awaited)."""
        from selenium.common.exceptions import WebDriverException

        try:
            return self._driver.execute_script(f"return ({expression});")
        except WebDriverException as e:
            raise BrowserError(f"JavaScript error in the page: {_first_line(e)}") from None

    def wait_for(self, expression: str, timeout: Optional[float] = None, poll: float = 0.05):
        """Wait until ``expression`` is truthy in the page; returns its value."""
        from selenium.common.exceptions import TimeoutException
        from selenium.webdriver.support.wait import WebDriverWait

        seconds = self.timeout if timeout is None else timeout
        try:
            return WebDriverWait(self._driver, seconds, poll_frequency=poll).until(
                lambda _: self.evaluate(expression))
        except TimeoutException:
            raise BrowserError(f"the page did not reach `{expression}` within "
                               f"{seconds:g} s") from None

    def open(self, url: str) -> None:
        """Load ``url`` and wait until the document has loaded."""
        self._driver.get(url)
        self.wait_for("document.readyState === 'complete'")

    def next_frame(self) -> None:
        """Wait until the page has drawn two more animation frames."""
        self.evaluate("new Promise(done => requestAnimationFrame(() => "
                      "requestAnimationFrame(() => done(true))))")

    def screenshot(self) -> bytes:
        """The viewport as PNG bytes."""
        return self._driver.get_screenshot_as_png()


def _first_line(error) -> str:
    text = (getattr(error, "msg", None) or str(error)).strip()
    return text.splitlines()[0] if text else type(error).__name__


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

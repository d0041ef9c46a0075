"""What several subcommands share: the progress bar and the scenario arguments."""

import _thread
import contextlib
import signal
import sys
import threading
import time

__all__ = ["ProgressBar", "add_scenario_arguments", "scenario_of", "route_stop_signals",
           "stop_signals_deferred"]

_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_ROUTED = False


def route_stop_signals() -> bool:
    """Take SIGINT and SIGTERM away from every thread but one that waits for them and passes
    each to the main thread's Python handler (``_thread.interrupt_main``): call it first, in
    the main thread, before other threads start. Without it a signal can be lost to a C
    library that swaps in its own SIGINT handler while it runs (Clp does, during its LPs).
    Returns False (nothing changed) outside the main thread or without ``sigwait``."""
    global _ROUTED
    if _ROUTED:
        return True
    if (threading.current_thread() is not threading.main_thread()
            or not hasattr(signal, "pthread_sigmask")):
        return False
    _ROUTED = True

    def terminate(signum, frame):
        raise SystemExit(128 + signum)

    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, terminate)  # interrupt_main ignores a SIG_DFL signal
    signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)

    def wait():
        while True:
            signum = signal.sigwait(_STOP_SIGNALS)
            with _DEFERRED["lock"]:
                if _DEFERRED["active"]:
                    _DEFERRED["pending"] = _DEFERRED["pending"] or signum
                    continue
            _thread.interrupt_main(signum)

    threading.Thread(target=wait, name="stop-signals", daemon=True).start()
    return True


_DEFERRED = {"lock": threading.Lock(), "active": False, "pending": None}


@contextlib.contextmanager
def stop_signals_deferred():
    """Hold SIGINT and SIGTERM (routed by :func:`route_stop_signals`) while the block runs and
    act on the first one after it: for code that must not be interrupted, such as the
    initialisation of pydrake's C++ module, which turns a KeyboardInterrupt raised inside it
    into a "Could not initialize pydrake" error with a trace. Without routing it only runs
    the block."""
    with _DEFERRED["lock"]:
        _DEFERRED["active"], _DEFERRED["pending"] = True, None
    try:
        yield
    finally:
        with _DEFERRED["lock"]:
            _DEFERRED["active"] = False
            pending, _DEFERRED["pending"] = _DEFERRED["pending"], None
    if pending is not None:
        _thread.interrupt_main(pending)


class ProgressBar:
    """A one-line text progress bar on stderr (a callable ``(done, total)``)."""

    def __init__(self, label, stream=None, width=30):
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.start = time.perf_counter()

    #: Seconds between two lines in a log file, when no quarter of the run passes.
    LOG_INTERVAL = 30.0

    def __call__(self, done, total):
        frac = 0.0 if total <= 0 else min(1.0, done / total)
        n = int(round(frac * self.width))
        now = time.perf_counter()
        elapsed = now - self.start
        line = (f"{self.label:<28} [{'#' * n}{'.' * (self.width - n)}] "
                f"{100 * frac:5.1f}%  {elapsed:6.1f} s{self._pace(done, now)}")
        if getattr(self.stream, "isatty", lambda: False)():
            self.stream.write("\r" + line + ("\n" if frac >= 1.0 else ""))
        else:  # a log file: one line per quarter (or LOG_INTERVAL), not one per update
            quarter = int(frac * 4)
            if (quarter == getattr(self, "_last_quarter", -1)
                    and now - getattr(self, "_last_line", now) < self.LOG_INTERVAL):
                return
            self._last_quarter, self._last_line = quarter, now
            self.stream.write(line + "\n")
        self.stream.flush()

    def _pace(self, done, now) -> str:
        """The real-time factor since the previous update (simulated s per wall s), so that a
        run that starts to crawl shows it at once; the first update has none to compare."""
        previous = getattr(self, "_previous", None)
        self._previous = (done, now)
        if previous is None or now <= previous[1]:
            return ""
        factor = (done - previous[0]) / (now - previous[1])
        return f"  {factor:.2g}x real time"

    def end_line(self):
        """End a partly drawn bar on a terminal, so that a message starts on its own line."""
        if getattr(self.stream, "isatty", lambda: False)():
            self.stream.write("\n")
            self.stream.flush()


def add_scenario_arguments(parser, positional=True):
    """SCENARIO (or ``--scenario``) and the repeatable ``--set KEY.PATH=VALUE``."""
    help_text = "scenario YAML file or shipped scenario name (default: paper_section6)"
    if positional:
        parser.add_argument("scenario", nargs="?", default=None, help=help_text)
    else:
        parser.add_argument("--scenario", default=None, help="base " + help_text)
    parser.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                        help="override one scenario field (a YAML value); repeatable")


def scenario_of(args):
    """The scenario the arguments of :func:`add_scenario_arguments` name, layered."""
    from cdpr_drake.scenario.scenario import load_scenario

    return load_scenario(args.scenario, overrides=args.set)

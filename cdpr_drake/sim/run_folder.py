"""Run folders: checked and claimed before a run, logs appended during it, a marker last.

A run folder holds one run and nothing else:

==================  =================================================================
``scenario.yaml``   the scenario, written when the folder is claimed (before the run)
``logs_columns.json``  the column names of each logged signal, in the order of the rows
``logs.stream``     during the run: the samples so far, appended in chunks (see below)
``logs.npz``        at the end of the run (complete or not): every sample, compressed
``stats.json``      the simulator's statistics, ``complete`` and why a run did not end
``COMPLETE``        written last, only by a run that reached its end
==================  =================================================================

``logs.stream`` is raw little-endian float64 rows, one per logged sample: the time, then the
columns of each signal in the order of ``logs_columns.json``. It is appended after every chunk
of simulated time, so a run killed hard (SIGKILL, a power cut) keeps every sample up to its
last chunk; a run that ends in any other way (complete, stopped early, interrupted, failed)
replaces it by ``logs.npz``. :meth:`cdpr_drake.sim.simulate.Results.load` reads either.

Every file is written under a temporary name in the folder and renamed, so a reader never
sees half a file; the temporary names start with ``.tmp-`` and are removed on every error.
Files follow the process umask. Every OSError (no space left, file too large, read-only) is
raised as :class:`OutputError`, one line naming the file and the fix.
"""

import errno
import json
import os
import shutil
from typing import Callable, Optional

import numpy as np

__all__ = ["OutputError", "RunFolderError", "RunFolder", "check_output", "RUN_FILES",
           "COMPLETE_MARKER", "LOG_STREAM", "read_log_stream"]

COMPLETE_MARKER = "COMPLETE"
LOG_STREAM = "logs.stream"
#: Every file a run folder may hold (``health.json``: the run's health verdict;
#: ``replay.html``: its 3-D replay, written by the command line and the main job).
RUN_FILES = ("scenario.yaml", "logs_columns.json", LOG_STREAM, "logs.npz", "stats.json",
             "health.json", "replay.html", COMPLETE_MARKER)
_TMP_PREFIX = ".tmp-"

_HINTS = {
    errno.ENOSPC: "free some disk space or choose another --output",
    errno.EDQUOT: "free some of your disk quota or choose another --output",
    errno.EFBIG: "the file exceeds the size the system allows (ulimit -f); raise the limit, "
                 "log less often (log_period) or choose another --output",
    errno.EROFS: "the file system is read-only; choose another --output",
    errno.EACCES: "you may not write there; choose another --output",
    errno.EPERM: "you may not write there; choose another --output",
    errno.ENOTDIR: "a part of the path is a file, not a folder; choose another --output",
}


class OutputError(RuntimeError):
    """The output folder cannot be used, or a file in it cannot be written."""


class RunFolderError(ValueError):
    """A file of a saved run cannot be read: damaged, truncated, or not what a run writes."""


def unreadable(folder, name, reason) -> RunFolderError:
    """The one-line error for a damaged file ``name`` of the run folder ``folder``."""
    folder = os.path.abspath(os.fspath(folder))
    return RunFolderError(
        f"{os.path.join(folder, name)} is unreadable ({reason}): the file is damaged or "
        f"truncated; run the scenario again with `cdpr-drake simulate "
        f"{os.path.join(folder, 'scenario.yaml')} --output {folder} --overwrite`")


def _os_error(e: OSError, path, doing="write") -> OutputError:
    reason = os.strerror(e.errno) if e.errno else str(e)
    code = errno.errorcode.get(e.errno, "")
    hint = _HINTS.get(e.errno, "check the folder or choose another --output")
    return OutputError(f"cannot {doing} {os.fspath(path)}: {reason}"
                       f"{f' ({code})' if code else ''}; {hint}")


def _entries(folder) -> list:
    return sorted(os.listdir(folder))


def check_output(folder, overwrite: bool = False) -> str:
    """Check, without changing anything, that ``folder`` can take a new run; return its
    absolute path. Raises :class:`OutputError` naming the problem and the fix:

    * the path is a file, or a part of it is;
    * the folder holds a previous run (without ``overwrite``);
    * the folder holds files that are not a run's (even with ``overwrite``: they are the
      user's, and replacing the folder would delete them);
    * the folder, or the parent it would be created in, is not writable.
    """
    path = os.path.abspath(os.fspath(folder))
    if os.path.lexists(path) and not os.path.isdir(path):
        raise OutputError(f"output {path} is a file, not a folder; choose a folder (it is "
                          f"created if missing)")
    if os.path.isdir(path):
        names = _entries(path)
        foreign = [n for n in names if n not in RUN_FILES and not n.startswith(_TMP_PREFIX)]
        if foreign:
            shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
            raise OutputError(f"output {path} is not empty and holds files that are not a "
                              f"run's ({shown}); choose an empty or new folder")
        if names and not overwrite:
            what = ("a completed run" if COMPLETE_MARKER in names else
                    "an incomplete run")
            raise OutputError(f"output {path} holds {what}; pass --overwrite (overwrite=True) "
                              f"to replace it whole, or choose another folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(f"cannot write in {path}: permission denied; choose a writable "
                              f"--output")
        return path
    parent = path
    while not os.path.isdir(parent):
        if os.path.lexists(parent):
            raise OutputError(f"cannot create {path}: {parent} is a file, not a folder; "
                              f"choose another --output")
        parent = os.path.dirname(parent)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot create {path}: {parent} is not writable; choose a "
                          f"writable --output")
    return path


class RunFolder:
    """A claimed run folder. ``RunFolder(path, overwrite)`` checks it (:func:`check_output`),
    replaces a previous run whole when ``overwrite`` is True, creates the folder and writes
    ``scenario_yaml`` into it: after the constructor the folder is the new run's and only its.
    """

    def __init__(self, folder, scenario_yaml: str, overwrite: bool = False):
        self.path = check_output(folder, overwrite)
        self._stream = None
        self._stream_path = os.path.join(self.path, LOG_STREAM)
        try:
            if os.path.isdir(self.path) and _entries(self.path):
                self._replace_previous_run()
            os.makedirs(self.path, exist_ok=True)
        except OSError as e:
            raise _os_error(e, self.path, "create") from None
        self.write_text("scenario.yaml", scenario_yaml)

    def _replace_previous_run(self):
        # Rename first, so that the folder never holds old and new files together.
        parent, name = os.path.split(self.path)
        trash = os.path.join(parent, f"{_TMP_PREFIX}{name}-replaced-{os.getpid()}")
        os.rename(self.path, trash)
        os.makedirs(self.path)
        shutil.rmtree(trash, ignore_errors=True)

    def file(self, name) -> str:
        return os.path.join(self.path, name)

    # -- atomic whole files ----------------------------------------------------------------
    def write(self, name, write: Callable, binary: bool = False) -> str:
        """Write file ``name`` atomically with ``write(file_object)``."""
        return atomic_write(self.file(name), write, binary)

    def write_text(self, name, text: str) -> str:
        return self.write(name, lambda f: f.write(text))

    def write_json(self, name, data) -> str:
        return self.write(name, lambda f: json.dump(data, f, indent=1, default=float))

    def remove(self, name) -> None:
        try:
            os.unlink(self.file(name))
        except FileNotFoundError:
            pass
        except OSError as e:
            raise _os_error(e, self.file(name), "remove") from None

    # -- the log stream ----------------------------------------------------------------------
    def start_log(self, columns: dict) -> None:
        """Write ``logs_columns.json`` and open an empty ``logs.stream``."""
        self.write_json("logs_columns.json", columns)
        try:
            self._stream = open(self._stream_path, "wb")
        except OSError as e:
            raise _os_error(e, self._stream_path) from None

    def append_log(self, rows: np.ndarray) -> None:
        """Append samples (n, 1 + width) [time, columns...] and flush them to the OS."""
        if self._stream is None or rows.size == 0:
            return
        try:
            self._stream.write(np.ascontiguousarray(rows, dtype="<f8").tobytes())
            self._stream.flush()
        except OSError as e:
            self.close_log()
            raise _os_error(e, self._stream_path) from None

    def close_log(self) -> None:
        if self._stream is not None:
            try:
                self._stream.close()
            except OSError:
                pass
            self._stream = None


def atomic_write(path, write: Callable, binary: bool = False) -> str:
    """Write ``path`` with ``write(file_object)`` under a temporary name in the same folder,
    then rename it into place. The file follows the umask; on any error the temporary file is
    removed and an OSError becomes an :class:`OutputError` naming ``path``."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(folder, f"{_TMP_PREFIX}{os.getpid()}-{os.path.basename(path)}")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)  # the umask applies
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(e, OSError):
            raise _os_error(e, path) from None
        raise
    return path


def read_log_stream(path, columns: dict) -> tuple:
    """``(time (n,), {signal: (n, width)})`` from a ``logs.stream`` file; a partial last row
    (the process killed while appending) is dropped."""
    widths = [len(c) for c in columns.values()]
    width = 1 + sum(widths)
    raw = np.fromfile(path, dtype="<f8")
    rows = raw[: (raw.size // width) * width].reshape(-1, width)
    signals, start = {}, 1
    for name, w in zip(columns, widths):
        signals[name] = rows[:, start:start + w].copy()
        start += w
    return rows[:, 0].copy(), signals


def stream_path(folder) -> Optional[str]:
    path = os.path.join(os.fspath(folder), LOG_STREAM)
    return path if os.path.exists(path) else None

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

Every file is written under a temporary name in the folder, flushed to the disk (fsync) and
renamed, so a reader never sees half a file; the temporary name says what it is,
``<name>.partial-<pid>`` (``scenario.yaml.partial-4242``), and is removed on every error. Only a
process killed between the write and the rename (SIGKILL, a power cut) leaves one:
:func:`leftovers` finds them, and :func:`check_output` and ``Results.load`` name them. At the
end of a run ``logs.stream`` is removed only once ``logs.npz`` is on the disk, so a disk that
fills up on the final write leaves the samples in the stream.

Files follow the process umask. Every OSError (no space left, file too large, read-only) is
raised as :class:`OutputError`, one line naming the file and the fix. :func:`check_space`
refuses, before a run, a folder that cannot be written or whose disk (or the file-size limit,
``ulimit -f``) cannot take what the run will write.

:class:`StudyFolder` is the folder of a study of many runs (``cdpr-drake run``): its own files
(``INCOMPLETE`` while it is written, ``COMPLETE`` last) and the previous study's files moved
aside, so that it never mixes two studies.
"""

import errno
import json
import os
import re
import shutil
import time
from typing import Callable, Optional

import numpy as np

__all__ = ["OutputError", "RunFolderError", "RunFolder", "check_output", "RUN_FILES",
           "COMPLETE_MARKER", "INCOMPLETE_MARKER", "LOG_STREAM", "read_log_stream", "leftovers",
           "describe_leftovers", "check_space", "run_bytes", "StudyFolder"]

COMPLETE_MARKER = "COMPLETE"
LOG_STREAM = "logs.stream"
#: Every file a run folder may hold (``health.json``: the run's health verdict;
#: ``replay.html``: its 3-D replay, written by the command line and the main job).
RUN_FILES = ("scenario.yaml", "logs_columns.json", LOG_STREAM, "logs.npz", "stats.json",
             "health.json", "replay.html", COMPLETE_MARKER)
#: Written first into a study's folder and removed after its ``COMPLETE``.
INCOMPLETE_MARKER = "INCOMPLETE"
_TMP_PREFIX = ".tmp-"
_PARTIAL = re.compile(r"^(?P<name>.+)\.partial-(?P<pid>\d+)$")


def partial_name(path) -> str:
    """The temporary name of a file being written: ``<path>.partial-<pid>``."""
    return f"{os.fspath(path)}.partial-{os.getpid()}"


def leftovers(folder) -> list:
    """The names in ``folder`` of files a killed process was writing (``*.partial-<pid>``)."""
    try:
        return sorted(n for n in os.listdir(folder) if _PARTIAL.match(n))
    except OSError:
        return []


def describe_leftovers(names) -> str:
    """One phrase naming each leftover: what it was to become and who wrote it."""
    parts = []
    for n in names:
        m = _PARTIAL.match(n)
        parts.append(f"{n} (an unfinished write of {m['name']} by process {m['pid']}, killed "
                     f"before it finished)" if m else n)
    return ", ".join(parts)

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
        foreign = [n for n in names if n not in RUN_FILES and not n.startswith(_TMP_PREFIX)
                   and not _PARTIAL.match(n)]
        if foreign:
            shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
            raise OutputError(f"output {path} is not empty and holds files that are not a "
                              f"run's ({shown}); choose an empty or new folder")
        if names and not overwrite:
            what = ("a completed run" if COMPLETE_MARKER in names else
                    "an incomplete run")
            left = [n for n in names if _PARTIAL.match(n)]
            if left:
                what += f" with leftovers of a killed write: {describe_leftovers(left)}"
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
    tmp = partial_name(os.path.join(folder, os.path.basename(path)))
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)  # the umask applies
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())  # on the disk before the name says it is whole
        os.replace(tmp, path)
        _sync_folder(folder)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(e, OSError):
            raise _os_error(e, path) from None
        raise
    return path


def _sync_folder(folder) -> None:
    """Flush a folder's entries (a rename) to the disk; a no-op where folders cannot be
    opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _existing_parent(path) -> str:
    parent = os.path.abspath(os.fspath(path))
    while not os.path.isdir(parent):
        parent = os.path.dirname(parent)
    return parent


def _size(n) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} bytes"


#: Bytes of a run folder besides its logs: the scenario, statistics and verdict, and
#: replay.html (~2.5 MB of Meshcat's page, plus its recording, per simulated second).
RUN_FOLDER_OVERHEAD = 3_000_000
REPLAY_BYTES_PER_SECOND = 100_000


def run_bytes(duration: float, log_period: float, width: int) -> tuple:
    """``(needed, largest)`` [bytes] of one run folder: at its peak (the final write, when
    ``logs.stream`` and ``logs.npz``, at most as large, are both on the disk) and its largest
    file (the stream: float64 rows of the time and ``width`` columns, one per log period)."""
    samples = int(duration / log_period) + 2
    stream = samples * (1 + int(width)) * 8
    return (2 * stream + RUN_FOLDER_OVERHEAD + int(REPLAY_BYTES_PER_SECOND * duration),
            stream)


def check_space(folder, needed: int, largest: Optional[int] = None) -> None:
    """Refuse, before a run, a ``folder`` (or the parent it would be created in) that cannot
    be written (a probe file is created and removed: a read-only file system says so even to
    root), whose disk has less than ``needed`` bytes free, or whose file-size limit
    (``ulimit -f``) is below ``largest`` bytes (the largest file the run writes; default
    ``needed``). Raises :class:`OutputError` naming the folder and the space needed."""
    where = _existing_parent(folder)
    probe = os.path.join(where, f".write-probe-{os.getpid()}")
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600))
        os.unlink(probe)
    except OSError as e:
        raise _os_error(e, where, "write in") from None
    free = shutil.disk_usage(where).free
    if free < needed:
        raise OutputError(f"cannot write the run into {os.path.abspath(os.fspath(folder))}: "
                          f"it needs about {_size(needed)}, and the disk of {where} has "
                          f"{_size(free)} free; free some disk space, log less often "
                          f"(log_period) or choose another --output")
    largest = needed if largest is None else largest
    try:
        import resource

        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    except (ImportError, OSError, ValueError):
        return
    if limit != resource.RLIM_INFINITY and 0 <= limit < largest:
        raise OutputError(f"cannot write the run into {os.path.abspath(os.fspath(folder))}: "
                          f"its largest file needs about {_size(largest)}, and the file-size "
                          f"limit (ulimit -f) is {_size(limit)}; raise the limit, log less "
                          f"often (log_period) or shorten the run")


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


class StudyFolder:
    """The folder of a study of many runs (``cdpr-drake run``), claimed whole.

    ``StudyFolder(path, entries, overwrite=False, needed=0)`` checks the folder
    (:func:`check_space` with ``needed`` bytes), then clears it of a previous study: the
    names in ``entries`` (the study's files and folders) and the markers are moved into a new
    sibling folder ``<path>.previous-<YYYYmmdd-HHMMSS>`` (``previous``), or, with
    ``overwrite``, deleted. Other files in the folder (another tool's) are left alone. The
    previous ``COMPLETE`` goes first, so that a folder caught half-cleared is visibly not
    whole. It then writes ``INCOMPLETE``; :meth:`complete` writes ``COMPLETE`` and removes it.
    A study interrupted at any point thus leaves ``INCOMPLETE`` and no ``COMPLETE``."""

    def __init__(self, path, entries, overwrite: bool = False, needed: int = 0):
        self.path = os.path.abspath(os.fspath(path))
        if os.path.lexists(self.path) and not os.path.isdir(self.path):
            raise OutputError(f"output {self.path} is a file, not a folder; choose a folder "
                              f"(it is created if missing)")
        check_space(self.path, needed)
        self.previous = None
        names = ((COMPLETE_MARKER, INCOMPLETE_MARKER) + tuple(n for n in entries if n not in (
            COMPLETE_MARKER, INCOMPLETE_MARKER)))
        try:
            os.makedirs(self.path, exist_ok=True)
            used = [n for n in names if os.path.lexists(os.path.join(self.path, n))]
            if used:
                self._clear(used, overwrite)
        except OSError as e:
            raise _os_error(e, self.path, "prepare") from None
        atomic_write(os.path.join(self.path, INCOMPLETE_MARKER), lambda f: f.write(
            f"written by process {os.getpid()} at {time.strftime('%Y-%m-%d %H:%M:%S')}: this "
            f"folder is being written, or its study was interrupted; its files are not a "
            f"whole study until COMPLETE replaces this file\n"))

    def _clear(self, used, overwrite):
        stamp = time.strftime("%Y%m%d-%H%M%S")
        target = f"{self.path}.previous-{stamp}"
        if os.path.lexists(target):
            target = f"{target}-{os.getpid()}"
        if overwrite:
            target = os.path.join(os.path.dirname(self.path),
                                  f"{_TMP_PREFIX}{os.path.basename(self.path)}-{os.getpid()}")
        os.makedirs(target)
        for name in used:  # COMPLETE first: the names are in that order
            os.rename(os.path.join(self.path, name), os.path.join(target, name))
        if overwrite:
            shutil.rmtree(target, ignore_errors=True)
        else:
            self.previous = target

    def file(self, name) -> str:
        return os.path.join(self.path, name)

    def complete(self, note: str = "the study reached its end; its files are whole") -> None:
        """Write ``COMPLETE`` (last of all the study's files) and remove ``INCOMPLETE``."""
        atomic_write(self.file(COMPLETE_MARKER), lambda f: f.write(note + "\n"))
        try:
            os.unlink(self.file(INCOMPLETE_MARKER))
        except FileNotFoundError:
            pass
        except OSError as e:
            raise _os_error(e, self.file(INCOMPLETE_MARKER), "remove") from None

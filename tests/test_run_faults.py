"""Disk faults and hard kills around a run folder, each injected: a disk that fills up on the
final ``logs.npz``, a full disk, a file-size limit or a read-only folder before the run, and
SIGKILL between a temporary write and its rename."""

import errno
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from cdpr_drake.scenario.scenario import load_scenario
from cdpr_drake.sim import run_folder
from cdpr_drake.sim.results import Results
from cdpr_drake.sim.run_folder import LOG_STREAM, OutputError, check_output, leftovers
from cdpr_drake.sim.simulate import simulate

SHORT = ["duration=0.03"]


def _enospc(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_disk_full_on_the_final_logs_npz_keeps_every_sample_loadable(tmp_path, monkeypatch):
    reference = simulate(load_scenario(overrides=SHORT))  # the same run, in memory
    monkeypatch.setattr(np, "savez_compressed", _enospc)
    folder = tmp_path / "run"
    with pytest.raises(OutputError, match=r"logs\.npz: No space left on device \(ENOSPC\)"):
        simulate(load_scenario(overrides=SHORT), output=folder)
    monkeypatch.undo()
    names = os.listdir(folder)
    assert LOG_STREAM in names and "logs.npz" not in names and "COMPLETE" not in names
    assert not leftovers(folder)  # the failed write's temporary file is gone
    back = Results.load(folder)
    assert not back.complete
    np.testing.assert_array_equal(back.time, reference.time)
    for name in reference.signals:
        np.testing.assert_array_equal(back[name], reference[name])


def test_the_stream_goes_only_after_logs_npz_is_synced_and_renamed(tmp_path, monkeypatch):
    order = []
    real = {"fsync": os.fsync, "replace": os.replace, "unlink": os.unlink}
    monkeypatch.setattr(os, "fsync", lambda fd: (order.append("fsync"), real["fsync"](fd)))
    monkeypatch.setattr(os, "replace", lambda a, b: (order.append(f"replace {os.path.basename(b)}"),
                                                     real["replace"](a, b)))
    monkeypatch.setattr(os, "unlink", lambda p: (order.append(f"unlink {os.path.basename(p)}"),
                                                 real["unlink"](p)))
    simulate(load_scenario(overrides=SHORT), output=tmp_path / "run")
    monkeypatch.undo()
    npz, stream = order.index("replace logs.npz"), order.index(f"unlink {LOG_STREAM}")
    assert order[npz - 1] == "fsync" and npz < stream


def test_a_full_disk_is_refused_before_the_run_naming_the_folder_and_the_space(tmp_path,
                                                                              monkeypatch):
    usage = run_folder.shutil.disk_usage(tmp_path)
    monkeypatch.setattr(run_folder.shutil, "disk_usage",
                        lambda p: usage._replace(free=100_000))
    folder = tmp_path / "run"
    with pytest.raises(OutputError) as info:
        simulate(load_scenario(overrides=["duration=1.0"]), output=folder)
    message = str(info.value)
    assert f"cannot write the run into {folder}: it needs about" in message
    assert "MB" in message and "100 kB free" in message and "\n" not in message
    assert not folder.exists()  # nothing simulated, nothing written


def test_a_read_only_folder_is_refused_before_the_run_even_for_root(tmp_path, monkeypatch):
    real_open = os.open

    def read_only(path, *args, **kwargs):  # what a read-only file system answers
        if ".write-probe-" in os.fspath(path):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", read_only)
    with pytest.raises(OutputError, match=rf"cannot write in {tmp_path}: Read-only file system "
                                          r"\(EROFS\); the file system is read-only"):
        simulate(load_scenario(overrides=SHORT), output=tmp_path / "run")
    assert not (tmp_path / "run").exists()


KILL_AT_RENAME = """\
import os, signal, sys
real_replace = os.replace
def replace(src, dst, *a, **k):
    if os.fspath(dst).endswith("scenario.yaml"):
        os.kill(os.getpid(), signal.SIGKILL)  # between the write and its rename
    return real_replace(src, dst, *a, **k)
os.replace = replace
from cdpr_drake.sim.simulate import simulate
simulate(overrides=["duration=0.03"], output=sys.argv[1])
"""


def test_sigkill_between_a_write_and_its_rename_leaves_a_file_named_for_what_it_is(tmp_path):
    folder = tmp_path / "run"
    done = subprocess.run([sys.executable, "-c", KILL_AT_RENAME, str(folder)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == -signal.SIGKILL, done.stderr
    names = os.listdir(folder)
    assert len(names) == 1 and names[0].startswith("scenario.yaml.partial-"), names
    pid = names[0].rsplit("-", 1)[1]
    with pytest.raises(FileNotFoundError, match=rf"has no scenario\.yaml.*it holds "
                                                rf"scenario\.yaml\.partial-{pid} \(an "
                                                rf"unfinished write of scenario\.yaml by "
                                                rf"process {pid}, killed"):
        Results.load(folder)
    with pytest.raises(OutputError, match=r"an incomplete run with leftovers of a killed write: "
                                          r"scenario\.yaml\.partial-"):
        check_output(folder)
    simulate(load_scenario(overrides=SHORT), output=folder, overwrite=True)  # replaced whole
    assert not leftovers(folder) and Results.load(folder).complete


def test_results_load_names_a_leftover_beside_a_whole_run(tmp_path):
    folder = tmp_path / "run"
    simulate(load_scenario(overrides=SHORT), output=folder)
    (folder / "health.json.partial-999").write_text("{")
    back = Results.load(folder)
    assert back.complete and "health.json.partial-999 (an unfinished write of health.json by " \
                              "process 999" in back.stats["leftovers"]

"""``cdpr-drake run`` (what ``make run`` calls) interrupted while it re-runs into a used results
folder: SIGINT, SIGTERM or SIGKILL during its second run. The folder is visibly incomplete,
never a mix of the new logs and the old summary; the interrupted run is saved, marked
incomplete; the run before it is whole (verdict, replay, COMPLETE); the exit status is 130 or
143 with one line. Ctrl-C during the first second (imports) prints one line too."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from cdpr_drake.sim.results import Results

CLI = [sys.executable, "-m", "cdpr_drake.cli"]


def _old_run(folder):
    (folder / "logs" / "stiffness").mkdir(parents=True)
    for name in ("COMPLETE", "health.json", "replay.html"):
        (folder / "logs" / "stiffness" / name).write_text("old")
    (folder / "summary.json").write_text('{"old": true}')
    (folder / "summary.md").write_text("old 4-s summary")
    (folder / "COMPLETE").write_text("old\n")


def _wait_for(path, text, process, timeout=300):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if process.poll() is not None:
            raise AssertionError(f"the run ended first: {path.read_text()}")
        if text in path.read_text():
            return
        time.sleep(0.1)
    raise AssertionError(f"{text!r} never appeared in {path}")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_an_interrupted_re_run_leaves_a_visibly_incomplete_folder(tmp_path, sig):
    folder = tmp_path / "results"
    _old_run(folder)
    stderr = tmp_path / "stderr.txt"
    with open(stderr, "w") as err:
        # 2 s of simulated time: the second run lasts long enough for the signal to land in it
        p = subprocess.Popen(CLI + ["run", "--output", str(folder), "--quick",
                                    "--duration", "2"], stdout=subprocess.DEVNULL,
                             stderr=err)
        try:
            _wait_for(stderr, "minimum tension", p)  # the second run's progress: it runs
            p.send_signal(sig)
            code = p.wait(timeout=120)
        finally:
            if p.poll() is None:
                p.kill()
    text = stderr.read_text()
    # The old run is moved aside whole, next to the folder.
    [previous] = [n for n in os.listdir(tmp_path) if n.startswith("results.previous-")]
    assert (tmp_path / previous / "summary.md").read_text() == "old 4-s summary"
    assert (tmp_path / previous / "logs" / "stiffness" / "COMPLETE").exists()
    # The folder: marked incomplete, no summary, no marker; nothing old in it.
    names = set(os.listdir(folder))
    assert "INCOMPLETE" in names and "COMPLETE" not in names, names
    assert "summary.json" not in names and "summary.md" not in names
    # The first run finished whole: logs, verdict, replay, then its marker.
    first = folder / "logs" / "stiffness"
    assert {"COMPLETE", "health.json", "replay.html", "logs.npz"} <= set(os.listdir(first))
    assert Results.load(first).complete
    assert json.loads((first / "health.json").read_text())["verdict"] in ("ok", "warn", "fail")
    # The interrupted run: saved, without its marker.
    second = folder / "logs" / "min_tension"
    assert not (second / "COMPLETE").exists()
    saved = Results.load(second)
    assert not saved.complete
    if sig == signal.SIGKILL:  # what the stream had (appended each simulated second)
        assert code == -signal.SIGKILL
        return
    assert saved.time.size > 0
    assert code == 128 + sig, text
    assert "Traceback" not in text
    notice, *lines = [line for line in text.splitlines() if line.startswith("cdpr-drake")]
    assert f"the previous run's files in {folder} are moved to" in notice
    assert len(lines) == 1, text
    assert signal.Signals(sig).name in lines[0] and "marked INCOMPLETE" in lines[0]
    assert saved.stats["interrupted"]["signal"] == signal.Signals(sig).name
    assert (second / "health.json").exists()  # the verdict of what it logged


def test_ctrl_c_while_the_libraries_import_is_one_line(tmp_path):
    p = subprocess.Popen(CLI + ["run", "--output", str(tmp_path / "r"), "--quick"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    maps, end = f"/proc/{p.pid}/maps", time.monotonic() + 60
    while time.monotonic() < end and p.poll() is None:  # until Drake's libraries load
        with open(maps) as f:
            if "pydrake" in f.read():
                break
        time.sleep(0.02)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    # pydrake's C++ initialisation holds the signal; the command acts on it right after.
    assert err.strip().splitlines() in (["cdpr-drake: interrupted (SIGINT)"],
                                        ["cdpr-drake run: interrupted (SIGINT)"]), err

"""Run folders: claimed before the run, logs kept through signals, stops and disk errors."""

import dataclasses
import errno
import json
import os
import resource
import shutil
import signal
import stat
import subprocess
import sys
import time

import numpy as np
import pytest

from cdpr_drake.model.rig import load_rig
from cdpr_drake.sim.run_folder import (
    COMPLETE_MARKER, LOG_STREAM, OutputError, RunFolder, atomic_write, check_output)
from cdpr_drake.scenario.scenario import load_scenario
from cdpr_drake.sim.results import Results
from cdpr_drake.sim.simulate import simulate

CLI = [sys.executable, "-c", "import sys; from cdpr_drake.cli import main; sys.exit(main())"]

# A scenario whose wall time is small: the pitch held, PD servo, constant wind, the
# min-tension QP, coarse logging. About 4 simulated seconds per wall second on 2 cores.
FAST = """\
name: fast_probe
duration: {duration}
log_period: {log_period}
trajectory: !PitchRampTrajectory {{beta_rate: 0.0}}
controller: !PdConfig {{}}
wind: !ConstantWind {{}}
tension: {{criterion: !MinTensionCriterion {{}}}}
simulator_config: {{max_step_size: 0.004}}
"""


def _fast(tmp_path, duration):
    path = tmp_path / "fast.yaml"
    path.write_text(FAST.format(duration=duration, log_period=min(0.05, duration)))
    return path


def _tmp_files(folder):
    return [n for n in os.listdir(folder) if n.startswith(".tmp")]


@pytest.fixture()
def short():
    return load_scenario(overrides=["duration=0.02", "name=short"])


def _never(done, total):
    raise AssertionError("the run started although its output folder is unusable")


def test_an_unusable_output_is_refused_before_simulating(tmp_path, short):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        simulate(short, output=a_file, progress=_never)
    with pytest.raises(OutputError, match="a_file is a file, not a folder"):
        simulate(short, output=a_file / "run", progress=_never)
    users = tmp_path / "users"
    users.mkdir()
    (users / "thesis.tex").write_text("mine")
    for overwrite in (False, True):  # the user's files are never replaced
        with pytest.raises(OutputError, match="not a run's .thesis.tex"):
            simulate(short, output=users, progress=_never, overwrite=overwrite)
    assert os.listdir(users) == ["thesis.tex"]
    assert a_file.read_text() == "not a folder"


def _without_file_permission_override():
    """A command prefix that makes root obey file permissions (as any user does)."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.fail("running as root needs util-linux's setpriv to test a read-only folder")
    return ["setpriv", "--bounding-set=-dac_override,-dac_read_search"]


def test_a_read_only_output_is_one_line_before_simulating(tmp_path):
    scenario = _fast(tmp_path, 0.02)
    read_only = tmp_path / "read_only"
    read_only.mkdir()
    read_only.chmod(0o555)
    try:
        done = subprocess.run(_without_file_permission_override() + CLI + [
            "simulate", str(scenario), "--output", str(read_only / "run")],
            capture_output=True, text=True, timeout=300)
    finally:
        read_only.chmod(0o755)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines == [f"cdpr-drake simulate: cannot create {read_only / 'run'}: {read_only} is "
                     f"not writable; choose a writable --output"]
    assert os.listdir(read_only) == []


def test_a_rerun_refuses_a_used_folder_and_overwrite_replaces_it_whole(tmp_path, short):
    folder = tmp_path / "run"
    first = simulate(short, output=folder)
    assert first.complete and (folder / COMPLETE_MARKER).exists()
    (folder / "replay.html").write_text("<html/>")  # a file only the old run has
    with pytest.raises(OutputError, match="holds a completed run; pass --overwrite"):
        simulate(short, output=folder, progress=_never)
    assert (folder / "replay.html").exists()
    again = load_scenario(overrides=["duration=0.01", "name=again"])
    second = simulate(again, output=folder, overwrite=True)
    assert sorted(os.listdir(folder)) == [COMPLETE_MARKER, "health.json", "logs.npz",
                                          "logs_columns.json", "scenario.yaml", "stats.json"]
    back = Results.load(folder)
    assert back.scenario.name == "again" and back.complete
    np.testing.assert_array_equal(back.time, second.time)
    assert not _tmp_files(tmp_path) and not _tmp_files(folder)
    # An incomplete run is a used folder too.
    (folder / COMPLETE_MARKER).unlink()
    with pytest.raises(OutputError, match="holds an incomplete run"):
        check_output(folder)


def test_files_follow_the_umask(tmp_path, short):
    old = os.umask(0o027)
    try:
        simulate(short, output=tmp_path / "run")
    finally:
        os.umask(old)
    for name in os.listdir(tmp_path / "run"):
        mode = stat.S_IMODE(os.stat(tmp_path / "run" / name).st_mode)
        assert mode == 0o640, (name, oct(mode))


@pytest.mark.parametrize("sig, at", [(signal.SIGTERM, 10.0), (signal.SIGINT, 2.0)])
def test_a_signal_keeps_loadable_logs_marked_incomplete(tmp_path, sig, at):
    """SIGTERM 10 s into a 60-s run (SIGINT, Ctrl-C, 2 s in): one line on stderr, no
    traceback, exit status 128 + the signal, every sample up to the signal kept."""
    scenario = _fast(tmp_path, 60.0)
    folder = tmp_path / "run"
    # start_new_session: a real Ctrl-C reaches the whole process group; SIGINT is sent to
    # the process here, which must not inherit an "ignore SIGINT" from the test runner.
    proc = subprocess.Popen(CLI + ["simulate", str(scenario), "--output", str(folder)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        reached = 0.0
        while reached < at:
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            time.sleep(0.2)
            stream = folder / LOG_STREAM
            if stream.exists() and (folder / "logs_columns.json").exists():
                width = 1 + sum(len(c) for c in json.loads(
                    (folder / "logs_columns.json").read_text()).values())
                rows = stream.stat().st_size // (8 * width)
                if rows:
                    raw = np.fromfile(stream, dtype="<f8")[: rows * width]
                    reached = raw.reshape(rows, width)[-1, 0]
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("cdpr-drake")]
    assert len(lines) == 1 and signal.Signals(sig).name in lines[0], err
    assert "complete: false" in lines[0]
    back = Results.load(folder)
    assert not back.complete
    assert back.stats["interrupted"]["signal"] == signal.Signals(sig).name
    assert at <= back.time[-1] < 60.0
    np.testing.assert_allclose(np.diff(back.time[:-1]), 0.05, atol=1e-9)  # no sample lost
    assert back.scenario.name == "fast_probe"
    assert not (folder / COMPLETE_MARKER).exists() and not (folder / LOG_STREAM).exists()
    assert not _tmp_files(folder)


def test_a_killed_run_leaves_its_appended_samples_loadable(tmp_path, short):
    """What SIGKILL leaves: logs.stream with a half-written last row, no logs.npz."""
    folder = RunFolder(tmp_path / "run", "name: killed\nduration: 1.0\n")
    columns = {"a": ["x", "y"], "b": ["z"]}
    folder.start_log(columns)
    rows = np.arange(12.0).reshape(3, 4)  # [time, x, y, z] x 3 samples
    folder.append_log(rows)
    folder._stream.write(b"\0" * 12)  # a row cut short by the kill
    folder._stream.flush()
    back = Results.load(folder.path)
    assert not back.complete and back.stats["killed"]["time"] == 8.0
    np.testing.assert_array_equal(back.time, [0.0, 4.0, 8.0])
    np.testing.assert_array_equal(back["a"], rows[:, 1:3])
    np.testing.assert_array_equal(back["b"], rows[:, 3:])
    assert back.scenario.name == "killed"
    folder.close_log()


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("saved") / "run"
    simulate(load_scenario(overrides=["duration=0.02", "name=saved"]), output=folder)
    return folder


def _damaged_copy(saved_run, tmp_path, name, damage):
    folder = tmp_path / "damaged"
    shutil.copytree(saved_run, folder)
    damage(folder / name)
    return folder


def _truncate(path):
    with open(path, "r+b") as f:
        f.truncate(os.path.getsize(path) // 2)


@pytest.mark.parametrize("name, damage, reason", [
    ("logs.npz", _truncate, "not a whole NumPy archive"),
    ("logs_columns.json", lambda p: p.write_text('{"time": ['), "not JSON"),
    ("logs_columns.json", lambda p: p.write_text('["w1"]'), "holds a list"),
    ("health.json", lambda p: p.write_text('{"verdict": "ok"}'), "not a health verdict"),
])
def test_a_damaged_run_file_is_one_line_naming_it_and_the_fix(saved_run, tmp_path, capsys,
                                                              name, damage, reason):
    from cdpr_drake.cli import main
    from cdpr_drake.sim.run_folder import RunFolderError

    folder = _damaged_copy(saved_run, tmp_path, name, damage)
    with pytest.raises(RunFolderError) as info:
        Results.load(folder)
    message = str(info.value)
    assert str(folder / name) in message and reason in message
    assert "--overwrite" in message and "\n" not in message
    for argv in (["plot", str(folder), "--output", str(tmp_path / "figs")],
                 ["replay", str(folder)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(folder / name) in err and "Traceback" not in err
    assert not (folder / "replay.html").exists()


def test_disk_errors_are_one_line_naming_the_file(tmp_path):
    def no_space(f):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    target = tmp_path / "logs.npz"
    with pytest.raises(OutputError) as info:
        atomic_write(target, no_space, binary=True)
    assert str(info.value).startswith(f"cannot write {target}: No space left on device (ENOSPC)")
    assert "\n" not in str(info.value)
    assert os.listdir(tmp_path) == []  # no temporary file left behind

    # A file-size limit the log stream would outgrow: refused before the run, nothing written.
    scenario = _fast(tmp_path, 20.0)

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))

    done = subprocess.run(CLI + ["simulate", str(scenario), "--output", str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=300, preexec_fn=limit)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("cdpr-drake")]
    assert len(lines) == 1, done.stderr
    assert f"cannot write the run into {tmp_path / 'run'}: its largest file needs" in lines[0]
    assert "the file-size limit (ulimit -f) is 200 kB" in lines[0]
    assert not (tmp_path / "run").exists()


def test_hopeless_runs_stop_cleanly_with_a_reason(tmp_path):
    # 100 kN upwards on a 1 kg body: the wires stretch ~1 m and it leaves the rig at once.
    blown = load_scenario(overrides=["duration=2.0",
                                     "wind=!ConstantWind {force: [0, 0, 1.0e+5]}"])
    r = simulate(blown, output=tmp_path / "blown")
    stopped = r.stats["stopped"]
    assert not r.complete and "workspace bound" in stopped["reason"]
    lo, hi = load_rig().workspace_bounds()
    p = r["aircraft_state"][-1, :3]
    assert np.any(p > hi) or np.any(p < lo)  # the last sample is the state at the stop
    assert r.time[-1] == pytest.approx(stopped["time"]) and stopped["time"] < 1.0
    back = Results.load(tmp_path / "blown")
    assert not back.complete and back.stats["stopped"] == stopped
    assert not (tmp_path / "blown" / COMPLETE_MARKER).exists()

    slow = load_scenario(overrides=["duration=20.0"])
    r = simulate(slow, max_wall=0.5)
    assert not r.complete and "max_wall" in r.stats["stopped"]["reason"]
    assert r.time[-1] < 20.0
    with pytest.raises(ValueError, match="max_wall"):
        simulate(slow, max_wall=-1)


def test_the_cli_exits_3_on_an_early_stop_and_takes_overwrite(tmp_path, capsys):
    from cdpr_drake.cli import main

    scenario = _fast(tmp_path, 30.0)
    out = str(tmp_path / "run")
    assert main(["simulate", str(scenario), "--output", out, "--max-wall", "0.5"]) == 3
    err = capsys.readouterr().err
    assert "stopped at t = " in err and "max_wall" in err and "complete: false" in err
    assert main(["simulate", str(scenario), "--output", out]) == 2
    assert "holds an incomplete run; pass --overwrite" in capsys.readouterr().err
    assert main(["simulate", str(scenario), "--output", out, "--overwrite",
                 "--set", "duration=0.05"]) == 0
    assert Results.load(out).complete


@dataclasses.dataclass
class SlowTorqueAfter:
    """A controller whose every evaluation takes ``delay`` seconds of wall-clock time from
    ``t0`` on (a user's block stuck in a slow call): a step then lasts several seconds, and no
    monitor runs in between."""

    t0: float = 0.1
    delay: float = 5.0


def _slow_torque(config, rig):
    from pydrake.systems.framework import LeafSystem

    t0, delay, torque = config.t0, config.delay, np.full(rig.num_wires, 0.1)

    class SlowTorque(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("torque", rig.num_wires, self.calc)

        def calc(self, context, out):
            if context.get_time() > t0:
                time.sleep(delay)
            out.SetFromVector(torque)

    return SlowTorque()


def test_a_run_stuck_inside_a_step_is_stopped_by_the_watchdog(tmp_path, monkeypatch,
                                                               clean_registry):
    import importlib

    import cdpr_drake as cd

    cd.register_block("controller", SlowTorqueAfter)(_slow_torque)

    simulate_module = importlib.import_module("cdpr_drake.sim.simulate")  # not the function
    monkeypatch.setattr(simulate_module, "STOP_GRACE", 0.3)
    monkeypatch.setattr(simulate_module, "STALL_LIMIT", 1.0)
    scenario = load_scenario(overrides=["duration=0.5"])
    # A stuck evaluation of 2.5 s outlasts the 1-s stall limit, the 0.3-s grace and the
    # watchdog's 0.1-s polls; the sleep itself is not cut short, so each run lasts >= 2.5 s.
    scenario.controller = SlowTorqueAfter(0.1, 2.5)
    start = time.monotonic()
    r = simulate(scenario, output=tmp_path / "stuck")
    assert time.monotonic() - start < 60  # not 500 steps x 3 evaluations x 2.5 s
    assert not r.complete and "no integration step ended in 1 s" in r.stats["stopped"]["reason"]
    assert r.stats["stopped"]["time"] == pytest.approx(0.1, abs=0.01)
    assert r.time[-1] <= 0.1 + 1e-9 and np.all(np.isfinite(r["aircraft_state"]))
    assert Results.load(tmp_path / "stuck").stats["stopped"] == r.stats["stopped"]
    # max_wall is kept inside a long step too.
    monkeypatch.setattr(simulate_module, "STALL_LIMIT", 1e9)
    scenario.controller = SlowTorqueAfter(0.05, 2.5)
    r = simulate(scenario, max_wall=1.0)
    assert "max_wall" in r.stats["stopped"]["reason"] and r.time[-1] <= 0.05 + 1e-9


def test_the_monitor_stops_on_a_non_finite_state():
    import importlib
    import time as _time

    from pydrake.systems.framework import EventStatus

    from cdpr_drake.sim.diagram import build_diagram

    simulate_module = importlib.import_module("cdpr_drake.sim.simulate")
    built = build_diagram(load_scenario(overrides=["duration=0.1"]))
    context = built.diagram.CreateDefaultContext()
    built.set_initial_conditions(context)
    guard = simulate_module._Guard(built, context, None, _time.perf_counter())
    assert guard(context) is None  # the start state is finite and at home
    x = context.get_mutable_continuous_state_vector()
    x.SetAtIndex(x.size() - 1, float("nan"))
    status = guard(context)
    assert status.severity() == EventStatus.Severity.kReachedTermination
    assert guard.stop == ("stopped", "the state is not finite (the simulation diverged)")
    assert "not finite" in status.message()


def test_the_monitor_reads_the_body_origin_from_the_shared_state_copy():
    """The guard finds O' by its rows in the root state vector: moving only the aircraft's
    own x past the bound (in its subsystem context) stops the run, naming that position."""
    import importlib
    import time as _time

    from cdpr_drake.sim.diagram import build_diagram

    simulate_module = importlib.import_module("cdpr_drake.sim.simulate")
    built = build_diagram(load_scenario(overrides=["duration=0.1"]))
    context = built.diagram.CreateDefaultContext()
    built.set_initial_conditions(context)
    guard = simulate_module._Guard(built, context, None, _time.perf_counter())
    aircraft = built.systems["aircraft"]
    own = aircraft.GetMyMutableContextFromRoot(context).get_mutable_continuous_state_vector()
    lo, hi = built.rig.workspace_bounds()
    own.SetAtIndex(1, float(hi[1]) + 0.25)
    x = context.get_continuous_state_vector().CopyToVector()
    assert guard(context, x) is not None
    kind, reason = guard.stop
    assert kind == "stopped" and "workspace bound" in reason
    assert f"{float(hi[1]) + 0.25:.3f}".rstrip("0") in reason

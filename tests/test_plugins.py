"""Blocks from the user's own files: a PID through the CLI by YAML tag, user blocks that equal
the built-ins (controller, wind, tension criterion), plugin errors that name the file and the
scenario, and scenarios with plugins that pickle and reload from another folder."""

import os
import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import cdpr_drake as cd
from cdpr_drake.cli import main
from cdpr_drake.scenario.scenario import ScenarioError, load_scenario, scenario_from_yaml

PID_PLUGIN = '''
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import LeafSystem

import cdpr_drake as cd


@dataclass
class {name}:
    kp: list[float] = field(default_factory=lambda: [10.0, 10.0] + [5.5] * 6)
    kd: list[float] = field(default_factory=lambda: [0.25, 0.25] + [0.15] * 6)
    ki: float = 0.0


class Pid(LeafSystem):
    """tau = kp e + kd e_dot + ki integral(e), e = theta_d - theta (no feed-forward)."""

    def __init__(self, rig, config):
        super().__init__()
        m = self._m = rig.num_wires
        self._gains = [np.asarray(g, float) for g in (config.kp, config.kd)] + [config.ki]
        self._ref = self.DeclareVectorInputPort("joint_reference", 3 * m)
        self._x = self.DeclareVectorInputPort("drive_state", 2 * m)
        self.DeclareContinuousState(m)
        self.DeclareVectorOutputPort("torque", m, self._torque)

    def _errors(self, context):
        m, ref, x = self._m, self._ref.Eval(context), self._x.Eval(context)
        return ref[:m] - x[:m], ref[m:2 * m] - x[m:]

    def _torque(self, context, output):
        kp, kd, ki = self._gains
        e, e_dot = self._errors(context)
        integral = context.get_continuous_state_vector().CopyToVector()
        output.SetFromVector(kp * e + kd * e_dot + ki * integral)

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetFromVector(self._errors(context)[0])


@cd.register_block("controller", {name})
def build(config, rig):
    return Pid(rig, config)
'''

WIND_PLUGIN = '''
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import LeafSystem

import cdpr_drake as cd


@dataclass
class UserConstantWind:
    wrench: list[float] = field(default_factory=lambda: [-1.0, 0.0, 8.0, 0.0, 0.1, 0.0])


class Steady(LeafSystem):
    def __init__(self, wrench):
        super().__init__()
        self._wrench = np.asarray(wrench, float)
        self.DeclareVectorOutputPort("aero_wrench", 6,
                                     lambda context, out: out.SetFromVector(self._wrench),
                                     prerequisites_of_calc={self.nothing_ticket()})


@cd.register_block("wind", UserConstantWind)
def build(config, rig):
    return Steady(config.wrench)
'''

CRITERION_PLUGIN = '''
from dataclasses import dataclass

import cdpr_drake as cd
from cdpr_drake.model.tension import MinTensionCriterion, make_tension_solver


@dataclass
class WrappedMinTension:
    pass


class Wrapper:
    """The built-in min-tension QP behind its public solve()."""

    def __init__(self, rig):
        self._inner = make_tension_solver(rig, MinTensionCriterion())
        self.m = rig.num_wires
        self.calls = 0

    def solve(self, geometry, F, eta, phi, N=None, previous_tensions=None):
        self.calls += 1
        return self._inner.solve(geometry, F, eta, phi, N, previous_tensions)


@cd.register_block("criterion", WrappedMinTension)
def build(config, rig):
    return Wrapper(rig)
'''


def _write(folder, name, text):
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def _max_differences(a, b, skip=()):
    """max |a - b| of every signal both runs logged."""
    assert set(a.signals) - set(skip) == set(b.signals) - set(skip)
    np.testing.assert_array_equal(a.time, b.time)
    return {k: float(np.max(np.abs(a[k] - b[k]))) for k in a.signals if k in b.signals}


def test_a_user_pid_runs_through_the_cli_by_yaml_tag(tmp_path, clean_registry):
    study = tmp_path / "study"
    study.mkdir()
    _write(study, "my_pid.py", PID_PLUGIN.format(name="CliPidConfig"))
    _write(study, "pid.yaml", "plugins: [my_pid.py]\nname: pid\nduration: 0.05\n"
                              "controller: !CliPidConfig {ki: 50.0}\n")
    out = tmp_path / "run"
    assert main(["simulate", str(study / "pid.yaml"), "--output", str(out)]) == 0
    results = cd.Results.load(out)
    assert results.time[-1] == pytest.approx(0.05)
    scenario = results.scenario
    assert type(scenario.controller).__name__ == "CliPidConfig"
    assert scenario.controller.ki == 50.0
    assert scenario.plugins == [str(study / "my_pid.py")]
    # The integral term acts: the drives' error is not the PD-only one.
    pd = cd.simulate(load_scenario(study / "pid.yaml", overrides=["controller.ki=0"]))
    assert np.max(np.abs(results["torque_command"] - pd["torque_command"])) > 1e-3
    # The saved scenario reloads the same blocks from any folder, in a fresh process, and a
    # pickled scenario unpickles there with its plugin.
    with open(tmp_path / "s.pickle", "wb") as f:
        pickle.dump(scenario, f)
    code = ("import pickle, cdpr_drake as cd; s = cd.load_scenario('run/scenario.yaml'); "
            "p = pickle.load(open('s.pickle', 'rb')); "
            "print(type(s.controller).__name__, s.controller.ki, p == s, type(p.controller).__module__)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["CliPidConfig", "50.0", "True", "my_pid"]


def _paired_runs(tmp_path, plugin, user_text, builtin_text, duration=0.2):
    _write(tmp_path, "plugin.py", plugin)
    user = scenario_from_yaml(f"plugins: [plugin.py]\nduration: {duration}\n{user_text}\n",
                              base_dir=str(tmp_path))
    builtin = scenario_from_yaml(f"duration: {duration}\n{builtin_text}\n")
    return cd.simulate(user), cd.simulate(builtin)


def test_a_user_pd_equals_the_built_in_pd(tmp_path, clean_registry):
    user, builtin = _paired_runs(tmp_path, PID_PLUGIN.format(name="UserPdConfig"),
                                 "controller: !UserPdConfig {}", "controller: !PdConfig {}")
    differences = _max_differences(user, builtin)
    assert max(differences.values()) <= 1e-9, differences
    # The run really is the PD servo: its drive errors are those of a PD without feed-forward.
    assert np.max(np.abs(user["drive_state"][:, :8] - user["joint_reference"][:, :8])) > 1e-3


def test_a_user_wind_equals_the_built_in_constant_wind(tmp_path, clean_registry):
    user, builtin = _paired_runs(tmp_path, WIND_PLUGIN, "wind: !UserConstantWind {}",
                                 "wind: !ConstantWind {}")
    # The user's block has no gust_velocity output: the signal is simply not logged.
    assert "gust_velocity" not in user.signals and "gust_velocity" in builtin.signals
    differences = _max_differences(user, builtin, skip=["gust_velocity"])
    assert max(differences.values()) <= 1e-9, differences
    np.testing.assert_array_equal(user["aero_wrench"][0], [-1.0, 0.0, 8.0, 0.0, 0.1, 0.0])


def test_a_user_tension_criterion_equals_the_built_in(tmp_path, clean_registry):
    user, builtin = _paired_runs(tmp_path, CRITERION_PLUGIN,
                                 "tension: {criterion: !WrappedMinTension {}}",
                                 "tension: {criterion: !MinTensionCriterion {}}")
    differences = _max_differences(user, builtin)
    assert max(differences.values()) <= 1e-9, differences
    # Min-tension solutions (tens of N), not the stiffness LP's (hundreds).
    assert user["desired_tension"].max() < 100


def test_a_missing_plugin_file_names_the_file_and_the_scenario(tmp_path):
    path = _write(tmp_path, "s.yaml", "plugins: [nowhere.py]\n")
    with pytest.raises(ScenarioError, match=r"scenario '.*s\.yaml': plugin file "
                                            r"'.*nowhere\.py' does not exist"):
        load_scenario(path)


def test_a_plugin_config_with_a_bare_list_field_is_told_the_annotation_to_write(tmp_path):
    _write(tmp_path, "bare_pid.py", """
        from dataclasses import dataclass, field

        import cdpr_drake as cd


        @dataclass
        class BarePidConfig:
            kp: list = field(default_factory=lambda: [1.0] * 8)


        @cd.register_block("controller", BarePidConfig)
        def build(config, rig):
            raise AssertionError("never built")
    """)
    path = _write(tmp_path, "s.yaml", "plugins: [bare_pid.py]\ncontroller: !BarePidConfig {}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "bare_pid.py" in message and "(line 12)" in message  # the decorator's line
    assert "field 'kp' is annotated bare `list`" in message and "write `list[float]`" in message
    assert "<class 'list'>" not in message


def test_a_plugin_that_fails_to_import_names_the_file_line_and_scenario(tmp_path, capsys):
    _write(tmp_path, "broken.py", "import math\n\nx = 1 / 0\n")
    path = _write(tmp_path, "s.yaml", "plugins: [broken.py]\n")
    with pytest.raises(ScenarioError, match=r"scenario '.*s\.yaml': plugin file '.*broken\.py' "
                                            r"failed to import \(line 3\): ZeroDivisionError"):
        load_scenario(path)
    assert main(["simulate", str(path), "--output", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "broken.py" in err and "s.yaml" in err and "Traceback" not in err
    _write(tmp_path, "bad_module.yaml", "plugins: [no_such_module_here]\n")
    with pytest.raises(ScenarioError, match=r"plugin module 'no_such_module_here' failed to "
                                            r"import: ModuleNotFoundError"):
        load_scenario(tmp_path / "bad_module.yaml")


def test_a_plugin_clashing_with_a_built_in_tag_is_refused(tmp_path, clean_registry):
    _write(tmp_path, "clash.py", PID_PLUGIN.format(name="PdConfig"))
    path = _write(tmp_path, "s.yaml", "plugins: [clash.py]\n")
    with pytest.raises(ScenarioError, match=r"clash\.py.*the tag !PdConfig is already "
                                            r"registered for the controller slot"):
        load_scenario(path)


def test_a_plugin_is_imported_once_and_module_names_work(tmp_path, clean_registry,
                                                          monkeypatch):
    _write(tmp_path, "once_pid.py", PID_PLUGIN.format(name="OncePidConfig"))
    a = scenario_from_yaml("plugins: [once_pid.py]\n", base_dir=str(tmp_path))
    b = scenario_from_yaml(f"plugins: [{tmp_path / 'once_pid.py'}]\n"
                           "controller: !OncePidConfig {}\n")
    assert a.plugins == b.plugins == [str(tmp_path / "once_pid.py")]
    assert sys.modules["once_pid"].OncePidConfig is type(b.controller)
    # An importable module name is imported as a module and stored as a name.
    monkeypatch.syspath_prepend(str(tmp_path))
    c = scenario_from_yaml("plugins: [once_pid]\ncontroller: !OncePidConfig {}\n")
    assert c.plugins == ["once_pid"] and type(c.controller) is type(b.controller)
    assert pickle.loads(pickle.dumps(b)) == b

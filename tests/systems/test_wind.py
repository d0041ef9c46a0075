"""Tests of the WindLoad system: ports, feedthrough, modes, turbulence, scalar conversion."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cdpr_drake.model.aero import REPLAY_EXAMPLE_PATH
from cdpr_drake.systems.wind import (
    ConstantWind,
    QuasiSteadyWind,
    ReplayWind,
    Turbulence,
    WindConfigError,
    WindLoad,
    WindLoad_,
    add_turbulence,
    load_wind_csv,
    seed_turbulence,
)

DEG = math.pi / 180.0
RHO, S, C, B = 1.225, 0.051, 0.100, 0.510


def state(beta=0.0, v=(0, 0, 0), w=(0, 0, 0)):
    x = np.zeros(13)
    x[0:3] = (0.0, 0.0, 0.42)
    x[3], x[5] = math.cos(beta / 2), math.sin(beta / 2)
    x[7:10] = v
    x[10:13] = w
    return x


def eval_wrench(system, x, time=0.0):
    ctx = system.CreateDefaultContext()
    ctx.SetTime(time)
    system.get_input_port(0).FixValue(ctx, x)
    return system.GetOutputPort("aero_wrench").Eval(ctx)


def write_csv(path, header, rows):
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join(str(v) for v in r) + "\n")
    return str(path)


def test_ports_and_sizes():
    w = WindLoad()
    assert w.num_input_ports() == 1 and w.num_output_ports() == 2
    assert w.GetInputPort("aircraft_state").size() == 13
    assert w.GetOutputPort("aero_wrench").size() == 6
    assert w.GetOutputPort("gust_velocity").size() == 3
    t = WindLoad(QuasiSteadyWind(turbulence=Turbulence(std=[0.1, 0.1, 0.1])))
    assert t.num_input_ports() == 2 and t.GetInputPort("turbulence_noise").size() == 3
    assert t.num_discrete_state_groups() == 1
    for cfg in (ConstantWind(), ReplayWind()):
        s = WindLoad(cfg)
        assert [s.get_input_port(i).get_name() for i in range(s.num_input_ports())] == [
            "aircraft_state"]
    with pytest.raises(RuntimeError, match="turbulence is disabled"):
        w.get_turbulence_noise_input_port()


def test_direct_feedthrough_declared():
    assert WindLoad().HasDirectFeedthrough(0, 0)
    assert not WindLoad().HasDirectFeedthrough(0, 1)
    assert not WindLoad(ConstantWind()).HasDirectFeedthrough(0, 0)
    assert not WindLoad(ReplayWind()).HasDirectFeedthrough(0, 0)
    t = WindLoad(QuasiSteadyWind(turbulence=Turbulence(std=[0.1, 0.0, 0.0])))
    assert t.HasDirectFeedthrough(0, 0) and not t.HasDirectFeedthrough(1, 0)


@pytest.mark.parametrize("beta_deg", [0.0, -5.0])
def test_default_model_at_rest_by_hand(beta_deg):
    """Default 1/18 model, 30 m/s, at rest: q S CL with the documented lift slope, polar, Cm,
    drag downstream (-x), lift up, moment about O' = -q S c Cm + r_A x F (world y)."""
    beta = beta_deg * DEG
    q = 0.5 * RHO * 30.0 ** 2
    ar = B * B / S
    alpha = -beta
    cl = 2 * math.pi * ar / (ar + 2) * (alpha + 2 * DEG)
    cd = 0.025 + cl * cl / (math.pi * 0.8 * ar)
    F = np.array([-q * S * cd, 0.0, q * S * cl])
    r = np.array([-0.035 * math.cos(beta), 0.0, 0.035 * math.sin(beta)])  # Ry(beta) (-0.035,0,0)
    My = -q * S * C * 0.02 + (r[2] * F[0] - r[0] * F[2])
    w = eval_wrench(WindLoad(), state(beta))
    np.testing.assert_allclose(w, [F[0], 0, F[2], 0, My, 0], rtol=1e-4, atol=1e-9)


def test_constant_mode():
    w = eval_wrench(WindLoad(ConstantWind(force=[1, 2, 3], moment=[4, 5, 6])), state(0.3))
    np.testing.assert_array_equal(w, [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(eval_wrench(WindLoad(ConstantWind()), state()),
                                  [-1.0, 0.0, 8.0, 0.0, 0.1, 0.0])
    with pytest.raises(WindConfigError, match="ConstantWind.moment"):
        WindLoad(ConstantWind(moment=[1.0, 2.0]))


def test_replay_interpolates_csv_rows(tmp_path):
    rows = [[0.0, 1, 2, 3, 4, 5, 6], [0.5, 3, 2, 1, 0, -1, -2], [2.0, 0, 0, 0, 0, 0, 0]]
    # extra column and shuffled order are allowed
    header = ["fz", "time", "fx", "fy", "note", "mx", "my", "mz"]
    csv_rows = [[r[3], r[0], r[1], r[2], "x", r[4], r[5], r[6]] for r in rows]
    path = write_csv(tmp_path / "loads.csv", header, csv_rows)
    s = WindLoad(ReplayWind(csv_path=path))
    ctx = s.CreateDefaultContext()
    port = s.GetOutputPort("aero_wrench")
    r = np.array(rows, dtype=float)
    for t, expected in [(0.0, r[0, 1:]), (0.25, 0.5 * (r[0, 1:] + r[1, 1:])),
                        (0.5, r[1, 1:]), (1.7, r[1, 1:] + (1.2 / 1.5) * (r[2, 1:] - r[1, 1:])),
                        (-1.0, r[0, 1:]), (9.0, r[2, 1:])]:
        ctx.SetTime(t)  # caching on: the time ticket must invalidate the output
        np.testing.assert_allclose(port.Eval(ctx), expected, rtol=1e-12, atol=1e-12)


def test_replay_of_shipped_example_against_its_rows():
    data = np.loadtxt(REPLAY_EXAMPLE_PATH, delimiter=",", skiprows=1)
    s = WindLoad(ReplayWind())  # default path: the shipped example in cdpr_drake/data
    ctx = s.CreateDefaultContext()
    for k in (0, 7, 23, 39):
        ctx.SetTime(0.5 * (data[k, 0] + data[k + 1, 0]))
        np.testing.assert_allclose(s.GetOutputPort("aero_wrench").Eval(ctx),
                                   0.5 * (data[k, 1:] + data[k + 1, 1:]), rtol=1e-9, atol=1e-12)


def test_csv_errors_are_clear(tmp_path):
    good = ["time", "fx", "fy", "fz", "mx", "my", "mz"]
    p = write_csv(tmp_path / "a.csv", ["time", "fx", "fy", "mx", "my", "mz"], [[0, 1, 2, 3, 4, 5]])
    with pytest.raises(WindConfigError, match=r"missing column\(s\) \['fz'\]"):
        load_wind_csv(p)
    p = write_csv(tmp_path / "b.csv", good, [[0, 0, 0, 0, 0, 0, 0], [0.2, 0, 0, 0, 0, 0, 0],
                                             [0.1, 0, 0, 0, 0, 0, 0]])
    with pytest.raises(WindConfigError, match="strictly increasing.*line 4 has time 0.1"):
        WindLoad(ReplayWind(csv_path=p))
    p = write_csv(tmp_path / "c.csv", good, [[0, 0, 0, "abc", 0, 0, 0]])
    with pytest.raises(WindConfigError, match="line 2: column 'fz' = 'abc' is not a number"):
        load_wind_csv(p)
    p = write_csv(tmp_path / "d.csv", good, [])
    with pytest.raises(WindConfigError, match="no data rows"):
        load_wind_csv(p)
    with pytest.raises(WindConfigError, match="no such file"):
        load_wind_csv(str(tmp_path / "missing.csv"))
    with pytest.raises(WindConfigError, match="QuasiSteadyWind, ConstantWind or ReplayWind"):
        WindLoad("wind")


def test_quasi_steady_responds_to_state_and_caching_disabled_is_identical():
    s = WindLoad()
    ctx = s.CreateDefaultContext()
    port = s.GetOutputPort("aero_wrench")
    x1, x2 = state(-0.05, v=(0.2, 0, -0.3), w=(0, 0.4, 0)), state(0.08)
    s.get_input_port(0).FixValue(ctx, x1)
    y1 = port.Eval(ctx).copy()
    s.get_input_port(0).FixValue(ctx, x2)
    y2 = port.Eval(ctx).copy()
    assert np.abs(y1 - y2).max() > 1.0  # the cache was invalidated by the input change
    nc = s.CreateDefaultContext()
    nc.DisableCaching()
    for x, y in ((x1, y1), (x2, y2)):
        s.get_input_port(0).FixValue(nc, x)
        np.testing.assert_array_equal(port.Eval(nc), y)
    r = WindLoad(ReplayWind())
    rc = r.CreateDefaultContext()
    rc.DisableCaching()
    rc.SetTime(1.23)
    c2 = r.CreateDefaultContext()
    c2.SetTime(1.23)
    np.testing.assert_array_equal(r.GetOutputPort("aero_wrench").Eval(rc),
                                  r.GetOutputPort("aero_wrench").Eval(c2))


def test_autodiff_conversion_derivative_matches_finite_differences():
    s = WindLoad()
    ad = s.ToAutoDiffXd()
    assert isinstance(ad, WindLoad_[AutoDiffXd])
    x0 = state(-0.07, v=(0.4, 0.3, -0.5), w=(0.1, 0.3, -0.2))
    ctx = ad.CreateDefaultContext()
    ad.get_input_port(0).FixValue(ctx, InitializeAutoDiff(x0).reshape(-1))
    y = ad.GetOutputPort("aero_wrench").Eval(ctx)
    jac = ExtractGradient(y)
    np.testing.assert_allclose([v.value() for v in y], eval_wrench(s, x0), rtol=1e-12)
    h = 1e-6
    for j in (5, 9, 11):  # quaternion y (pitch), plunge velocity, pitch rate
        e = np.zeros(13)
        e[j] = h
        fd = (eval_wrench(s, x0 + e) - eval_wrench(s, x0 - e)) / (2 * h)
        np.testing.assert_allclose(jac[:, j], fd, atol=1e-5 * max(1.0, np.abs(fd).max()))
    assert abs(jac[2, 9]) > 1.0  # lift depends on plunge velocity
    # constant and replay modes convert too; replay's derivative in time is the CSV slope
    ConstantWind_ad = WindLoad(ConstantWind()).ToAutoDiffXd()
    c = ConstantWind_ad.CreateDefaultContext()
    assert [v.value() for v in ConstantWind_ad.GetOutputPort("aero_wrench").Eval(c)][2] == 8.0
    rep = WindLoad(ReplayWind()).ToAutoDiffXd()
    rc = rep.CreateDefaultContext()
    rc.SetTime(AutoDiffXd(1.25, [1.0]))
    dz = rep.GetOutputPort("aero_wrench").Eval(rc)[2].derivatives()[0]
    times, loads = load_wind_csv("wind_replay_example.csv")
    k = int(np.searchsorted(times, 1.25)) - 1
    assert dz == pytest.approx((loads[k + 1, 2] - loads[k, 2]) / (times[k + 1] - times[k]))


TURB = Turbulence(std=[0.3, 0.1, 0.2], length_scale=0.2, sample_period=0.001)


def run_turbulence(seed, duration=1.0, turbulence=TURB):
    builder = DiagramBuilder()
    wind = builder.AddSystem(WindLoad(QuasiSteadyWind(turbulence=turbulence)))
    src = builder.AddSystem(ConstantVectorSource(state()))
    builder.Connect(src.get_output_port(), wind.get_input_port(0))
    noise = add_turbulence(builder, wind)
    gust_log = LogVectorOutput(wind.GetOutputPort("gust_velocity"), builder,
                               turbulence.sample_period)
    wrench_log = LogVectorOutput(wind.GetOutputPort("aero_wrench"), builder,
                                 turbulence.sample_period)
    diagram = builder.Build()
    sim = Simulator(diagram)
    seed_turbulence(noise, sim.get_mutable_context(), seed)
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    return (gust_log.FindLog(ctx).data().copy(), wrench_log.FindLog(ctx).data().copy())


def test_turbulence_is_reproducible_by_seed():
    g1, w1 = run_turbulence(7)
    g2, w2 = run_turbulence(7)
    g3, w3 = run_turbulence(8)
    np.testing.assert_array_equal(g1, g2)
    np.testing.assert_array_equal(w1, w2)
    assert np.abs(g1 - g3).max() > 0.05 and np.abs(w1 - w3).max() > 0.01
    assert np.abs(g1[:, 20:]).max() > 0.05  # the gust is not stuck at its zero start


def test_turbulence_statistics():
    """Stationary std = configured std per axis; lag-1 correlation exp(-V dt / L)."""
    g, _ = run_turbulence(123, duration=8.0)
    g = g[:, 100:]  # drop the start-up transient (zero initial gust, time constant 6.7 ms)
    np.testing.assert_allclose(g.std(axis=1), TURB.std, rtol=0.12)
    assert np.abs(g.mean(axis=1)).max() < 0.05
    a = math.exp(-30.0 * 0.001 / 0.2)
    x = g[0] - g[0].mean()
    rho1 = np.dot(x[:-1], x[1:]) / np.dot(x, x)
    assert rho1 == pytest.approx(a, abs=0.05)
    # white-noise variant (length_scale 0): no correlation between samples
    white = Turbulence(std=[0.5, 0.0, 0.0], length_scale=0.0, sample_period=0.002)
    gw, _ = run_turbulence(5, duration=4.0, turbulence=white)
    xw = gw[0, 10:]
    assert xw.std() == pytest.approx(0.5, rel=0.12)
    assert abs(np.dot(xw[:-1] - xw.mean(), xw[1:] - xw.mean()) / np.dot(xw - xw.mean(),
                                                                          xw - xw.mean())) < 0.1


def test_gust_acts_like_relative_air_velocity():
    """An upward gust g on a model at rest loads it like a model moving down at g in still
    free stream (same relative velocity), i.e. the gust enters the relative airflow."""
    s = WindLoad(QuasiSteadyWind(turbulence=TURB))
    ctx = s.CreateDefaultContext()
    s.get_input_port(0).FixValue(ctx, state(-0.03))
    ctx.get_mutable_discrete_state(0).SetFromVector([0.0, 0.0, 1.5])
    np.testing.assert_allclose(s.GetOutputPort("gust_velocity").Eval(ctx), [0, 0, 1.5])
    expected = eval_wrench(WindLoad(), state(-0.03, v=(0.0, 0.0, -1.5)))
    np.testing.assert_allclose(s.GetOutputPort("aero_wrench").Eval(ctx), expected, rtol=1e-12)
    with pytest.raises(WindConfigError, match="turbulence.std"):
        WindLoad(QuasiSteadyWind(turbulence=Turbulence(std=[0.1, -0.1, 0.0])))
    with pytest.raises(WindConfigError, match="turbulence disabled"):
        add_turbulence(DiagramBuilder(), WindLoad())


def test_wind_load_takes_the_rig_like_the_other_blocks():
    from cdpr_drake.model.rig import load_rig
    from cdpr_drake.systems.wind import ConstantWind, WindLoad

    rig = load_rig()
    cfg = ConstantWind(force=[1.0, 2.0, 3.0], moment=[0.1, 0.2, 0.3])
    for wind in (WindLoad(rig, cfg), WindLoad(cfg), WindLoad(rig, cfg).ToAutoDiffXd()):
        ctx = wind.CreateDefaultContext()
        wind.GetInputPort("aircraft_state").FixValue(ctx, np.r_[0, 0, 0.42, 1, 0, 0, 0, np.zeros(6)])
        out = wind.GetOutputPort("aero_wrench").Eval(ctx)
        np.testing.assert_allclose([float(getattr(v, "value", lambda: v)()) for v in out],
                                   [1, 2, 3, 0.1, 0.2, 0.3])
    assert type(WindLoad(rig).config()).__name__ == "QuasiSteadyWind"


@pytest.mark.parametrize("column, value, unit", [("fx", 1e300, "N"), ("mz", -2e6, "N m"),
                                                 ("time", 1e300, "s")])
def test_a_replay_csv_with_a_non_physical_value_is_refused_at_load(tmp_path, column, value,
                                                                   unit):
    from cdpr_drake.scenario.scenario import ScenarioError, load_scenario

    good = ["time", "fx", "fy", "fz", "mx", "my", "mz"]
    row = [0.5, -1.0, 0.0, 8.0, 0.0, 0.1, 0.0]
    row[good.index(column)] = value
    p = write_csv(tmp_path / "huge.csv", good, [[0, -1.0, 0, 8.0, 0, 0.1, 0], row])
    with pytest.raises(ScenarioError) as info:
        load_scenario(overrides=[f"wind=!ReplayWind {{csv_path: {p}}}"])
    message = str(info.value)
    assert (f"huge.csv, line 3: column {column!r} = {value:g}" in message
            and f"{unit} " in message and "wind" in message and "\n" not in message)
    # The shipped example and a rig-sized load still load.
    assert load_wind_csv(write_csv(tmp_path / "ok.csv", good, [[0.5] + [9e5] * 6]))[1][0, 0] \
        == 9e5

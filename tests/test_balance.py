"""The balance in the wind-tunnel diagram and offline: the scenario section and its tags, the
part in the diagram, the offline replay against the closed loop, the measurement a balance
must reach (ideal sensors, FK pose: within 2 % of the true force's range), and the contract
errors of users' blocks."""

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem

import cdpr_drake as cd
from cdpr_drake.systems.sensors import (
    Accelerometer, IdealAccelerometer, IdealEncoder, IdealTensionSensor, QuantizedEncoder, StrainGaugeSensor)
from cdpr_drake.scenario.balance_config import BalanceConfig
from cdpr_drake.systems.load_estimator import DesiredPose, ForwardKinematicsPose
from cdpr_drake.sim.balance import build_balance
from cdpr_drake.studies.balance_replay import logged_acceleration, replay_balance
from cdpr_drake.model.registry import BlockError, register_block
from cdpr_drake.studies.experiment import experiment_scenario
from cdpr_drake.scenario.scenario import (
    ScenarioError, load_scenario, scenario_from_yaml, scenario_to_yaml)

RIG = cd.load_rig()
M = RIG.num_wires
IDEAL = BalanceConfig(tension_sensor=IdealTensionSensor(), encoder=IdealEncoder(),
                      accelerometer=IdealAccelerometer())
WITH_ACCELEROMETER = ForwardKinematicsPose(acceleration="accelerometer")


def test_the_balance_section_reads_its_tags_and_round_trips():
    s = scenario_from_yaml("""
balance:
  enabled: true
  tension_sensor: !IdealTensionSensor {}
  encoder: !QuantizedEncoder {counts_per_turn: 1024, bias: [0.001]}
  accelerometer: !Accelerometer {linear_noise_std: 0.05}
  estimator: !DesiredPose {period: 0.004}
""")
    assert s.balance.enabled
    assert isinstance(s.balance.tension_sensor, IdealTensionSensor)
    assert s.balance.encoder == QuantizedEncoder(counts_per_turn=1024, bias=[0.001])
    assert s.balance.accelerometer == Accelerometer(linear_noise_std=0.05)
    assert s.balance.estimator == DesiredPose(period=0.004)
    assert scenario_from_yaml(scenario_to_yaml(s)) == s
    # An untagged mapping keeps the current block.
    kept = cd.load_scenario(overrides=["balance.tension_sensor.noise_std=0.7"])
    assert kept.balance.tension_sensor == StrainGaugeSensor(noise_std=0.7)
    assert cd.Scenario().balance == BalanceConfig()
    assert not cd.Scenario().balance.enabled


def test_the_balance_part_is_in_the_diagram_and_logged_and_the_replay_reproduces_it():
    """With balance.enabled the diagram has a third part whose outputs are logged; replaying
    the same blocks offline on the run's logs gives the same estimates bit for bit."""
    s = cd.load_scenario(overrides=["duration=0.2", "balance.enabled=true", "random_seed=5"])
    built = cd.build_diagram(s)
    assert {"balance", "tension_sensor", "encoder", "load_estimator"} <= set(built.systems)
    results = cd.simulate(s)
    assert results.columns["estimated_aero_wrench"] == ["fx", "fy", "fz", "mx", "my", "mz"]
    assert results.columns["measured_tension"] == list(RIG.wire_names)
    replay = replay_balance(results, {"in_loop": s.balance}, {"fk": s.balance.estimator})
    np.testing.assert_array_equal(replay.time, results.time[:-1])
    np.testing.assert_array_equal(replay.wrench["in_loop"]["fk"],
                                  results["estimated_aero_wrench"][1:])
    np.testing.assert_array_equal(replay.motion["in_loop"]["fk"],
                                  results["estimated_motion"][1:])
    # The balance does not act on the loop: the body moves as without it. (Its samples at
    # the log period are step ends; without it, so are periodic log samples.)
    plain = cd.simulate(cd.load_scenario(overrides=["duration=0.2", "random_seed=5",
                                                    "log_mode=periodic"]))
    np.testing.assert_array_equal(plain["aircraft_state"], results["aircraft_state"])


@pytest.mark.parametrize("override, field", [
    ("balance.tension_sensor.period=0", "StrainGaugeSensor.period"),
    ("balance.tension_sensor.noise_std=-1", "StrainGaugeSensor.noise_std"),
    ("balance.encoder.counts_per_turn=-5", "QuantizedEncoder.counts_per_turn"),
    ("balance.encoder.bias=[]", "QuantizedEncoder.bias"),
    ("balance.estimator.acceleration=wrong", "ForwardKinematicsPose.acceleration"),
    ("balance.accelerometer.angular_noise_std=-1", "Accelerometer.angular_noise_std"),
    ("balance.accelerometer.calibration_seed=-1", "Accelerometer.calibration_seed"),
    ("balance.tension_sensor.calibration_seed=-3", "StrainGaugeSensor.calibration_seed")])
def test_bad_sensor_values_in_a_scenario_name_the_field(override, field):
    with pytest.raises(ScenarioError, match=f"{override.split('=')[0].rsplit('.', 1)[0]}.*"
                                            f"{field.replace('.', '.')}"):
        load_scenario(overrides=[override])


def test_the_balance_part_feeds_the_gauge_noise_from_a_random_source():
    part = build_balance(BalanceConfig(), RIG)
    names = {s.get_name() for s in part.GetSystems()}
    assert {"tension_sensor", "encoder", "load_estimator",
            "tension_sensor_tension_noise_source"} <= names
    inputs = {part.get_input_port(i).get_name() for i in range(part.num_input_ports())}
    assert inputs == {"wire_tension", "drive_state", "desired_motion"}
    quiet = build_balance(BalanceConfig(tension_sensor=StrainGaugeSensor(noise_std=0.0)), RIG)
    assert not any("source" in s.get_name() for s in quiet.GetSystems())


@pytest.fixture(scope="module")
def manoeuvre():
    """The paper's 4-s manoeuvre with both criteria and the estimates of ideal sensors."""
    out = {}
    for key in ("stiffness", "min_tension"):
        results = cd.simulate(experiment_scenario(key))
        replay = replay_balance(results, {"ideal": IDEAL},
                                {"fk": ForwardKinematicsPose(), "desired": DesiredPose(),
                                 "fk_accelerometer": WITH_ACCELEROMETER})
        out[key] = results, replay
    return out


@pytest.mark.parametrize("key", ["stiffness", "min_tension"])
def test_with_ideal_sensors_the_fk_estimate_is_within_2_percent_of_the_force_range(manoeuvre,
                                                                                   key):
    """The balance's accuracy criterion, from 0.5 s on (the wind starts on a body balanced without it
    and the wire mode rings for ~0.3 s). The errors are computed here from the logs, not by
    cdpr_drake.studies.report; the desired-pose estimate is reported beside, and with the stiffness
    criterion's ~1 kN tensions its error is many times the FK one (K_g times the tracking
    error, docs/model.md §14)."""
    results, replay = manoeuvre[key]
    window = replay.time >= 0.5
    truth = results["aero_wrench"][:-1][window]
    force_range = np.max(truth[:, :3].max(0) - truth[:, :3].min(0))
    assert force_range > 25.0                                  # the lift's span, ~31 N
    errors = {}
    for source in ("fk", "desired"):
        e = replay.wrench["ideal"][source][window] - truth
        errors[source] = np.linalg.norm(e[:, :3], axis=1)
    assert errors["fk"].max() <= 0.02 * force_range, (errors["fk"].max(), force_range)
    # The FK pose is the actual pose (exact lengths from exact angles and tensions).
    state = results["aircraft_state"][:-1][window]
    np.testing.assert_allclose(replay.motion["ideal"]["fk"][window, :3], state[:, :3],
                               atol=1e-11)
    rms = {k: np.sqrt(np.mean(v ** 2)) for k, v in errors.items()}
    if key == "stiffness":
        assert rms["desired"] > 10 * rms["fk"]
    else:   # minimum tension: K_g is small, so is the desired-pose estimate's error
        assert rms["desired"] < 0.002 * force_range


@pytest.mark.parametrize("key", ["stiffness", "min_tension"])
def test_with_the_accelerometer_the_fk_estimate_holds_over_the_whole_manoeuvre(manoeuvre, key):
    """The balance's accuracy criterion from t = 0: ideal sensors, the FK pose and the accelerometer's
    acceleration. At the start the wind meets a body pre-tensioned without it, so the tensions
    do not carry the wind yet and the body's inertia does: an estimate with the desired
    acceleration misses it by most of the wind force, one with the measured acceleration does
    not. Errors computed here from the logs."""
    results, replay = manoeuvre[key]
    truth = results["aero_wrench"][:-1]
    force_range = np.max(truth[:, :3].max(0) - truth[:, :3].min(0))
    assert replay.time[0] == 0.0 and force_range > 30.0          # the lift's span, ~35 N

    def force_errors(source):
        return np.linalg.norm(replay.wrench["ideal"][source][:, :3] - truth[:, :3], axis=1)

    with_imu, with_desired = force_errors("fk_accelerometer"), force_errors("fk")
    assert np.all(np.isfinite(with_imu))
    assert with_imu.max() <= 0.02 * force_range, (with_imu.max(), force_range)
    assert with_desired[0] > 0.2 * force_range            # 8.9 N at t = 0: the wind's start
    assert with_desired[:150].max() > 100 * with_imu.max()
    # The accelerometer resolves the acceleration the plant had (ideal sensors, exact pose).
    np.testing.assert_allclose(replay.motion["ideal"]["fk_accelerometer"][:, 13:],
                               logged_acceleration(results, RIG)[:-1], rtol=1e-9, atol=1e-9)


def test_the_accelerometer_in_the_loop_is_the_replays_and_only_built_when_read():
    """With balance.enabled the rig exports aircraft_acceleration and the balance part builds
    its accelerometer only for an estimator that reads it; replaying the same blocks on the
    logs (where the acceleration comes from the logged state and wrenches) gives the closed
    loop's estimates bit for bit."""
    plain = cd.build_diagram(cd.load_scenario(overrides=["balance.enabled=true"]))
    assert "accelerometer" not in plain.systems
    assert plain.systems["rig"].HasOutputPort("aircraft_acceleration")
    assert not cd.build_diagram(cd.load_scenario()).systems["rig"].HasOutputPort(
        "aircraft_acceleration")
    s = cd.load_scenario(overrides=[
        "duration=0.2", "balance.enabled=true", "random_seed=3",
        "balance.estimator=!ForwardKinematicsPose {acceleration: accelerometer}"])
    assert s.balance.accelerometer == Accelerometer()
    results = cd.simulate(s)
    assert results.columns["measured_acceleration"] == ["fx", "fy", "fz", "alphax", "alphay",
                                                        "alphaz"]
    replay = replay_balance(results, {"in_loop": s.balance}, {"fk": s.balance.estimator})
    np.testing.assert_array_equal(replay.wrench["in_loop"]["fk"],
                                  results["estimated_aero_wrench"][1:])
    np.testing.assert_array_equal(replay.motion["in_loop"]["fk"],
                                  results["estimated_motion"][1:])
    np.testing.assert_allclose(logged_acceleration(results, RIG),
                               results["aircraft_acceleration"], rtol=0, atol=1e-12)


def test_the_stiffness_criterion_makes_the_desired_pose_estimate_worse(manoeuvre):
    def rms(key):
        results, replay = manoeuvre[key]
        w = replay.time >= 0.5
        e = replay.wrench["ideal"]["desired"][w] - results["aero_wrench"][:-1][w]
        return np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1)))

    assert rms("stiffness") > 5 * rms("min_tension")


def test_replay_refuses_periods_off_the_log_grid_and_unlogged_inputs(manoeuvre):
    results, _ = manoeuvre["min_tension"]
    with pytest.raises(ValueError, match=r"StrainGaugeSensor\.period is 0\.003 s, not a "
                                         r"multiple of the log period 0\.002 s"):
        replay_balance(results, {"x": BalanceConfig(
            tension_sensor=StrainGaugeSensor(period=0.003))}, {"fk": ForwardKinematicsPose()})
    partial = dataclasses.replace(results, signals={k: v for k, v in results.signals.items()
                                                    if k != "drive_state"})
    with pytest.raises(ValueError, match="input 'drive_state' of x is a signal the run did "
                                         "not log"):
        replay_balance(partial, {"x": IDEAL}, {"fk": ForwardKinematicsPose()})


@dataclass
class BalanceTestAngleOnly:
    pass


class _AngleOnly(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("drive_state", 2 * M)
        self.DeclareVectorOutputPort("measured_angle", M, lambda c, o: o.SetFromVector(
            np.zeros(M)), prerequisites_of_calc={self.nothing_ticket()})


def test_a_users_sensor_must_give_what_its_field_needs(clean_registry):
    register_block("sensor", BalanceTestAngleOnly)(lambda config, rig: _AngleOnly())
    s = cd.load_scenario(overrides=["balance.enabled=true",
                                    "balance.tension_sensor=!BalanceTestAngleOnly {}"])
    with pytest.raises(BlockError, match=r"balance\.tension_sensor is !BalanceTestAngleOnly, "
                                         r"whose block has no output 'measured_tension'"):
        cd.build_diagram(s)
    # In the encoder's field it is fine.
    s = cd.load_scenario(overrides=["balance.enabled=true", "duration=0.01",
                                    "balance.encoder=!BalanceTestAngleOnly {}",
                                    "balance.estimator=!DesiredPose {}"])
    assert "estimated_aero_wrench" in cd.simulate(s).signals


def test_an_unregistered_balance_tag_names_the_field():
    with pytest.raises(ScenarioError, match="balance.estimator"):
        cd.load_scenario(overrides=["balance.estimator=!NoSuchEstimator {}"])


@pytest.mark.parametrize("accelerometer", ["!Accelerometer {}", "!IdealAccelerometer {}"])
def test_the_closed_loop_with_the_balance_converts_to_autodiff(accelerometer):
    s = cd.load_scenario(overrides=[
        "balance.enabled=true", f"balance.accelerometer={accelerometer}",
        "balance.estimator=!ForwardKinematicsPose {acceleration: accelerometer}"])
    built = cd.build_diagram(s, log=False)
    ad = built.diagram.ToAutoDiffXd()
    balance = ad.GetSubsystemByName("balance")
    names = {balance.GetSubsystemByName(n).get_name()
             for n in ("tension_sensor", "encoder", "accelerometer", "load_estimator")}
    assert names == {"tension_sensor", "encoder", "accelerometer", "load_estimator"}
    # The converted plant's acceleration output is the float one's at the same state.
    plant, plant_ad = built.systems["aircraft"], ad.GetSubsystemByName("rig").GetSubsystemByName(
        "aircraft")
    ctx, ctx_ad = plant.CreateDefaultContext(), plant_ad.CreateDefaultContext()
    wrench = np.array([1.0, -2.0, 14.0, 0.2, 0.1, -0.3])
    for system, context in ((plant, ctx), (plant_ad, ctx_ad)):
        for port in ("wire_wrench", "aero_wrench"):
            value = wrench if system is plant else np.array([AutoDiffXd(v) for v in wrench])
            system.GetInputPort(port).FixValue(context, value)
    np.testing.assert_allclose(
        [v.value() for v in plant_ad.GetOutputPort("acceleration").Eval(ctx_ad)],
        plant.GetOutputPort("acceleration").Eval(ctx), rtol=1e-14, atol=1e-14)


def test_the_replay_seeds_its_sources_by_their_path_in_the_closed_loop():
    from cdpr_drake.sim.balance import BALANCE_PATH_IN_LOOP

    s = cd.load_scenario(overrides=["duration=0.01", "balance.enabled=true"])
    built = cd.build_diagram(s)
    balance = [src.GetSystemPathname() for src in built.random_sources
               if src.GetSystemPathname().startswith(BALANCE_PATH_IN_LOOP + "::")]
    assert balance   # the realistic tension sensor's noise source


@pytest.mark.parametrize("faults", [
    "[!TensionSensorFault {wire: w2, time: 0.05, mode: offset, bias: 15.0, noise_std: 0.4}, "
    "!TensionSensorFault {wire: w6, time: 0.08, mode: stuck}]",
    "[!EncoderFault {drive: w3, time: 0.04, bias: 0.02}]"])
def test_the_replay_of_a_faulted_run_is_the_closed_loops(faults):
    """Tension-sensor faults act between the gauges and the estimator in the replay as in the
    loop (their noise seeded alike); with an encoder fault the balance reads the faulted motor
    encoders, the servos' measured_drive_state, in the loop and offline. (Not an encoder
    fault's noise: its log holds each noise sample's reading after the sample, the loop's
    encoders read it before.)"""
    s = cd.load_scenario(overrides=["duration=0.15", "balance.enabled=true", "random_seed=4",
                                    f"faults={faults}"])
    results = cd.simulate(s)
    replay = replay_balance(results, {"in_loop": s.balance}, {"fk": s.balance.estimator})
    np.testing.assert_array_equal(replay.wrench["in_loop"]["fk"],
                                  results["estimated_aero_wrench"][1:])
    late = results.time[1:] > 0.1
    if "EncoderFault" in faults:
        # The faulted encoder's wire is misplaced by r b = 0.2 mm: the lengths disagree.
        assert np.abs(results["length_residual"][1:][late]).max() > 2e-5
    else:
        assert np.abs(results["measured_tension"][1:][late][:, 1]
                      - results["sensor_tension"][1:][late][:, 1]).min() > 10.0


def test_a_balance_block_with_an_input_no_part_outputs_is_refused_when_built(clean_registry):
    from pydrake.systems.framework import LeafSystem

    @dataclass
    class NeedsStrain:
        pass

    class StrainReader(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorInputPort("wire_strain", M)
            self.DeclareVectorOutputPort("measured_tension", M,
                                         lambda context, out: out.SetFromVector(np.zeros(M)))

    register_block("sensor", NeedsStrain)(lambda config, rig: StrainReader())
    s = cd.load_scenario(overrides=["balance.enabled=true"])
    s.balance.tension_sensor = NeedsStrain()
    with pytest.raises(BlockError, match=r"input 'wire_strain', which neither the rig nor the "
                                         r"control part outputs .*'wire_tension'"):
        cd.build_diagram(s)


def test_the_replay_of_a_run_stopped_early_ends_at_its_last_whole_sample():
    """A run stopped early (max_wall) may log a last sample at its stop time, off the log grid;
    the replay takes the run up to the sample before it (a tension-sensor fault included),
    while a complete run with an off-grid sample is still refused."""
    s = cd.load_scenario(overrides=["duration=2.0", "balance.enabled=true", "random_seed=2",
                                    "faults=[!TensionSensorFault {wire: w2, time: 0.01, "
                                    "noise_std: 1.0}]"])
    results = cd.simulate(s, max_wall=0.1)
    assert not results.complete
    # The same run on the grid (where it stopped depends on the machine) ...
    keep = len(results.time) - (0 if np.isclose(results.time[-1] - results.time[-2], 0.002)
                                else 1)
    aligned = dataclasses.replace(results, time=results.time[:keep],
                                  signals={k: v[:keep] for k, v in results.signals.items()})
    # ... and stopped between two log samples.
    stopped = dataclasses.replace(
        aligned, time=np.r_[aligned.time, aligned.time[-1] + 0.0007],
        signals={k: np.vstack([v, v[-1:]]) for k, v in aligned.signals.items()})
    for run in (aligned, stopped):
        replay = replay_balance(run, {"in_loop": s.balance}, {"fk": s.balance.estimator})
        assert replay.time[-1] == aligned.time[-2]
        np.testing.assert_array_equal(replay.wrench["in_loop"]["fk"],
                                      aligned["estimated_aero_wrench"][1:])
    with pytest.raises(ValueError, match="samples are not 0.002 s apart"):
        replay_balance(dataclasses.replace(stopped, complete=True), {"in_loop": s.balance},
                       {"fk": s.balance.estimator})


def test_a_users_tension_sensor_fault_reading_the_drives_replays_like_the_loop(clean_registry):
    """A user's fault block with both inputs of the fault contract, drive_state and
    sensor_tension: the replay feeds the drive state from the logs, as the loop does."""
    @dataclass
    class ScaledGauge:
        time: float = 0.04

    class ScaledGaugeBlock(LeafSystem):
        def __init__(self, time):
            super().__init__()
            self._time = time
            drive = self.DeclareVectorInputPort("drive_state", 2 * M)
            gauge = self.DeclareVectorInputPort("sensor_tension", M)
            self.DeclareVectorOutputPort("fault_active", 1, lambda c, o: o.SetAtIndex(
                0, float(c.get_time() >= self._time)))
            self.DeclareVectorOutputPort(
                "measured_tension", M, lambda c, o: o.SetFromVector(
                    gauge.Eval(c) * (1.0 + (c.get_time() >= self._time) * drive.Eval(c)[:M])))

    register_block("fault", ScaledGauge)(lambda config, rig: ScaledGaugeBlock(config.time))
    s = cd.load_scenario(overrides=["duration=0.1", "balance.enabled=true"])
    s.faults = [ScaledGauge()]
    results = cd.simulate(s)
    replay = replay_balance(results, {"in_loop": s.balance}, {"fk": s.balance.estimator})
    np.testing.assert_array_equal(replay.wrench["in_loop"]["fk"],
                                  results["estimated_aero_wrench"][1:])
    late = results.time > 0.06
    assert np.abs(results["measured_tension"][late] - results["sensor_tension"][late]).max() > 0.1

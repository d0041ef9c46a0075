"""Part 5 of the benchmark: what one evaluation of each block costs, and where a manoeuvre
run's wall time goes.

:func:`block_timings` times each block of the diagram on its own context (inputs fixed at
the values they have in the diagram, caches invalidated before each evaluation) and the
whole diagram's derivative; :func:`time_budget` multiplies these per-call costs by a run's
counts of derivative evaluations, samples and log samples.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np

__all__ = ["DERIVATIVE_PATH_OUTPUTS", "block_timings", "time_budget"]

#: Outputs of each block that a derivative evaluation uses (the rest are for the loggers).
DERIVATIVE_PATH_OUTPUTS = {
    "desired_trajectory": ("desired_motion",),
    "joint_reference": ("joint_reference",),
    "controller": ("torque",),
    "drives": (),
    "wires": ("wire_tension", "wire_wrench"),
    "wind": ("aero_wrench",),
    "aircraft": (),
}


def block_timings(scenario, n=2000, repeats=5, t_sample=1.0) -> dict:
    """Part 5: microseconds (CPU time) per evaluation of each block alone and of the whole
    diagram's time derivatives, at the state reached at ``t_sample`` s of the scenario.

    Each block gets its own context with the inputs it sees in the diagram fixed; every
    evaluation first invalidates its caches (new time, state and input values), then
    evaluates its derivative-path outputs (:data:`DERIVATIVE_PATH_OUTPUTS`) and its time
    derivatives; the cost of the invalidation alone is subtracted. Sampled blocks
    (tension optimiser, joint reference with a period) are timed per sample as well.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from cdpr_drake.sim.diagram import build_diagram

    s = copy.deepcopy(scenario)
    s.duration = t_sample
    built = build_diagram(s, log=False)
    sim = Simulator(built.diagram)
    ApplySimulatorConfig(s.simulator_config, sim)
    ctx = sim.get_mutable_context()
    ctx.SetTime(s.simulator_config.start_time)
    built.set_initial_conditions(ctx)
    sim.Initialize()
    sim.AdvanceTo(s.simulator_config.start_time + t_sample)
    clock = time.process_time
    out = {"per_evaluation_us": {}, "per_sample_us": {}}
    for name, ports in DERIVATIVE_PATH_OUTPUTS.items():
        system = built.systems.get(name)
        if system is None:
            continue
        sub = system.GetMyContextFromRoot(ctx)
        c = system.CreateDefaultContext()
        c.SetTimeStateAndParametersFrom(sub)
        inputs = []
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            if port.HasValue(sub):
                v = np.array(port.Eval(sub), copy=True)
                inputs.append((port, v))
                port.FixValue(c, v)
        xc = c.get_continuous_state_vector().CopyToVector()
        t0 = c.get_time()
        outs = [system.GetOutputPort(o) for o in ports]
        deriv = system.AllocateTimeDerivatives()

        def invalidate(k):
            c.SetTime(t0 + 1e-9 * (k % 2))
            if xc.size:
                c.SetContinuousState(xc)
            for port, v in inputs:
                port.FixValue(c, v)

        def work():
            for o in outs:
                o.Eval(c)
            if xc.size:
                system.CalcTimeDerivatives(c, deriv)

        for k in range(20):
            invalidate(k)
            work()
        best = float("inf")
        for _ in range(repeats):
            a = clock()
            for k in range(n):
                invalidate(k)
            base = clock() - a
            a = clock()
            for k in range(n):
                invalidate(k)
                work()
            best = min(best, (clock() - a - base) / n * 1e6)
        out["per_evaluation_us"][name] = best
    for name in ("tension_optimizer", "joint_reference"):
        system = built.systems.get(name)
        if system is None or system.num_discrete_state_groups() == 0:
            continue
        sub = system.GetMyContextFromRoot(ctx)
        c = system.CreateDefaultContext()
        c.SetTimeStateAndParametersFrom(sub)
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            if port.HasValue(sub):
                port.FixValue(c, np.array(port.Eval(sub), copy=True))
        t0 = c.get_time()
        m = max(10, n // 20)
        best = float("inf")
        for _ in range(repeats):
            a = clock()
            for k in range(m):
                c.SetTime(t0 + 1e-9 * (k % 2))
                system.EvalUniquePeriodicDiscreteUpdate(c)
            best = min(best, (clock() - a) / m * 1e6)
        out["per_sample_us"][name] = best
    d = built.diagram
    der = d.AllocateTimeDerivatives()
    x = ctx.get_continuous_state_vector().CopyToVector()
    t0 = ctx.get_time()

    def per_call(context, work):
        # Many short bursts: the best of them escapes a slow spell of a shared machine.
        best = float("inf")
        for _ in range(3 * repeats):
            a = clock()
            for k in range(n // 3 or 1):
                context.SetTime(t0 + 1e-9 * (k % 2))
                context.SetContinuousState(x)
                work()
            best = min(best, (clock() - a) / (n // 3 or 1) * 1e6)
        return best

    out["diagram_derivative_us"] = per_call(ctx, lambda: d.CalcTimeDerivatives(ctx, der))
    # A log sample's own cost: every logged signal after the derivative has run at the same
    # state (what the derivative computed is cached and shared), in the diagram with loggers.
    logged = build_diagram(s, log=True)
    lctx = logged.diagram.CreateDefaultContext()
    lctx.SetTimeStateAndParametersFrom(ctx)
    lder = logged.diagram.AllocateTimeDerivatives()
    mux = logged.diagram.GetSubsystemByName("log_mux")
    mux_ctx = mux.GetMyContextFromRoot(lctx)
    with_log = per_call(lctx, lambda: (
        logged.diagram.CalcTimeDerivatives(lctx, lder), mux.get_output_port().Eval(mux_ctx)))
    without = per_call(lctx,
                       lambda: logged.diagram.CalcTimeDerivatives(lctx, lder))
    out["log_sample_us"] = max(0.0, with_log - without)
    # A sample between two step ends (dense logging with error control): every logged
    # signal evaluated afresh at an interpolated state, nothing shared with a derivative.
    out["log_sample_inside_step_us"] = per_call(
        lctx, lambda: mux.get_output_port().Eval(mux_ctx))
    return out


def time_budget(entry, blocks, scenario) -> dict:
    """Where the wall time of a manoeuvre run (an entry of :func:`manoeuvre_benchmark`) goes,
    estimated from the per-call costs of :func:`block_timings`: derivative evaluations x the
    whole-diagram derivative, tension and joint-reference samples x their per-sample costs,
    log samples x a log sample's own cost (at a step end it shares the derivative's cached
    results; with dense logging and error control the samples fall between step ends and each
    is a fresh evaluation of the logged signals); ``other`` is the rest of the wall time
    (Drake's stepping and event handling, cache bookkeeping, the dense log's interpolation).
    Seconds, and fractions of the wall time."""
    duration = scenario.duration
    log_period = entry.get("log_period") or scenario.log_period
    n_tension = math.floor(duration / scenario.tension.period + 1e-9) + 1
    n_reference = (math.floor(duration / scenario.reference_period + 1e-9) + 1
                   if scenario.reference_period > 0 else 0)
    n_log = math.floor(duration / log_period + 1e-9) + 1
    per_sample = blocks.get("per_sample_us", {})
    parts = {
        "derivatives": entry["derivative_evaluations"] * blocks["diagram_derivative_us"],
        "tension_samples": n_tension * per_sample.get("tension_optimizer", 0.0),
        "reference_samples": n_reference * per_sample.get("joint_reference", 0.0),
        "logging": n_log * blocks.get(
            "log_sample_inside_step_us" if entry.get("log_mode") == "dense"
            and entry.get("error_control") else "log_sample_us", 0.0),
    }
    seconds = {k: v * 1e-6 for k, v in parts.items()}
    wall = entry["wall_time"]
    # The per-call costs are measured apart from the run; on a shared machine their sum can
    # exceed the run's wall time, and then nothing is left for "other" (never negative).
    seconds["other"] = max(0.0, wall - sum(seconds.values()))
    return {"wall_time": wall, "seconds": seconds,
            "fraction": {k: v / wall for k, v in seconds.items()},
            "estimated_over_wall": sum(parts.values()) * 1e-6 / wall,
            "counts": {"derivative_evaluations": entry["derivative_evaluations"],
                       "tension_samples": n_tension, "reference_samples": n_reference,
                       "log_samples": n_log}}


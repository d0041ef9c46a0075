"""cdpr_drake: redundantly actuated cable-driven parallel robots on Drake.

The public API (stable names)::

    import cdpr_drake as cd
    rig = cd.load_rig()                                   # the seed rig (Liu, Qiu & Duan 2011)
    geo = cd.wire_geometry(rig, p, R)                     # lengths, unit vectors, J (6 x m)
    K = cd.stiffness_matrix(rig, p, R, t)                 # 6x6, reels locked
    res = cd.distribute_tensions(rig, p, R, F)             # the stiffness LP (Eq. 21)
    res = cd.distribute_tensions(rig, p, R, F, criterion=cd.MinTensionCriterion())
    scenario = cd.load_scenario()                         # the paper's Section 6 scenario
    scenario = cd.load_scenario("my.yaml", overrides=["wind.airspeed=20"])   # layered
    built = cd.build_diagram(scenario)                    # Drake Diagram (rig + control parts)
    results = cd.simulate(scenario)                       # a cd.Results: time + named signals
    results = cd.Results.load("results/simulation")       # a saved run
    table = cd.sweep("sweep.yaml", "results/sweep", workers=2)   # many runs on Dask
    result = cd.tunnel_test("forced_pitch")               # a cd.TunnelTestResult (docs/model.md §15)

    @cd.register_block("controller", MyConfig)            # a block from the user's own file
    def build(config, rig): ...

Conventions: SI units; world frame z up; wrenches are [force; moment about O'] in
world coordinates; J t is the wires' wrench on the body, so J t + F = 0 in statics.
"""

# The names are imported on first use (PEP 562), so that ``import cdpr_drake.cli`` is quick
# and the command line can answer Ctrl-C during the seconds Drake and numba take to import.
_WHERE = {
    "ForwardKinematicsError": "cdpr_drake.model.kinematics",
    "WireGeometry": "cdpr_drake.model.kinematics",
    "forward_kinematics": "cdpr_drake.model.kinematics",
    "inverse_kinematics": "cdpr_drake.model.kinematics",
    "null_space_basis": "cdpr_drake.model.kinematics",
    "wire_geometry": "cdpr_drake.model.kinematics",
    "Rig": "cdpr_drake.model.rig", "RigError": "cdpr_drake.model.rig",
    "load_rig": "cdpr_drake.model.rig",
    "stiffness_matrix": "cdpr_drake.model.stiffness",
    "TensionResult": "cdpr_drake.model.tension",
    "MinTensionCriterion": "cdpr_drake.model.tension",
    "PaperCriterion": "cdpr_drake.model.tension",
    "PolygonCriterion": "cdpr_drake.model.tension",
    "StiffnessCriterion": "cdpr_drake.model.tension",
    "distribute_tensions": "cdpr_drake.model.tension",
    "make_tension_solver": "cdpr_drake.model.tension",
    "minimum_norm_tensions": "cdpr_drake.model.tension",
    "tension_bounds": "cdpr_drake.model.tension",
    "BlockError": "cdpr_drake.model.registry", "register_block": "cdpr_drake.model.registry",
    "Scenario": "cdpr_drake.scenario.scenario", "ScenarioError": "cdpr_drake.scenario.scenario",
    "load_scenario": "cdpr_drake.scenario.scenario",
    "build_control": "cdpr_drake.sim.diagram", "build_diagram": "cdpr_drake.sim.diagram",
    "build_rig": "cdpr_drake.sim.diagram",
    "Results": "cdpr_drake.sim.results",
    "SimulationError": "cdpr_drake.sim.simulate", "simulate": "cdpr_drake.sim.simulate",
    "SweepError": "cdpr_drake.studies.sweep", "sweep": "cdpr_drake.studies.sweep",
    "tunnel_test": "cdpr_drake.studies.tunnel_test",
    "TunnelTest": "cdpr_drake.studies.tunnel_test",
    "TunnelTestResult": "cdpr_drake.studies.tunnel_test",
    "load_tunnel_test": "cdpr_drake.studies.tunnel_test",
}


def __getattr__(name):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'cdpr_drake' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


__all__ = [
    "Rig", "RigError", "load_rig",
    "WireGeometry", "wire_geometry", "inverse_kinematics", "forward_kinematics",
    "ForwardKinematicsError", "null_space_basis",
    "stiffness_matrix",
    "TensionResult", "distribute_tensions", "make_tension_solver", "minimum_norm_tensions",
    "tension_bounds",
    "StiffnessCriterion", "MinTensionCriterion", "PaperCriterion", "PolygonCriterion",
    "register_block", "BlockError",
    "Scenario", "ScenarioError", "load_scenario",
    "build_diagram", "build_rig", "build_control",
    "simulate", "Results", "SimulationError",
    "sweep", "SweepError",
    "tunnel_test", "TunnelTest", "TunnelTestResult", "load_tunnel_test",
]

__version__ = "0.1.0"

"""cdpr_drake: redundantly actuated cable-driven parallel robots on Drake.

The public API (stable names)::

    import cdpr_drake as cd
    rig = cd.load_rig()                                   # the seed rig (Liu, Qiu & Duan 2011)
    geo = cd.wire_geometry(rig, p, R)                     # lengths, unit vectors, J (6 x m)
    K = cd.stiffness_matrix(rig, p, R, t)                 # 6x6, reels locked
    res = cd.distribute_tensions(rig, p, R, F, criterion="stiffness")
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

from cdpr_drake.model import scalars as _scalars  # noqa: F401 -- first: numba's cache fallback
from cdpr_drake.model.kinematics import (
    ForwardKinematicsError,
    WireGeometry,
    forward_kinematics,
    inverse_kinematics,
    null_space_basis,
    wire_geometry,
)
from cdpr_drake.model.rig import Rig, RigError, load_rig
from cdpr_drake.model.stiffness import stiffness_matrix
from cdpr_drake.model.tension import (
    TensionResult,
    distribute_tensions,
    make_tension_solver,
    minimum_norm_tensions,
    tension_bounds,
)
from cdpr_drake.model.registry import BlockError, register_block
from cdpr_drake.scenario.scenario import Scenario, ScenarioError, load_scenario
from cdpr_drake.sim.diagram import build_control, build_diagram, build_rig
from cdpr_drake.sim.results import Results
from cdpr_drake.sim.simulate import SimulationError, simulate
from cdpr_drake.studies.sweep import SweepError, sweep  # Dask is imported when a sweep runs

__all__ = [
    "Rig", "RigError", "load_rig",
    "WireGeometry", "wire_geometry", "inverse_kinematics", "forward_kinematics",
    "ForwardKinematicsError", "null_space_basis",
    "stiffness_matrix",
    "TensionResult", "distribute_tensions", "make_tension_solver", "minimum_norm_tensions",
    "tension_bounds",
    "register_block", "BlockError",
    "Scenario", "ScenarioError", "load_scenario",
    "build_diagram", "build_rig", "build_control",
    "simulate", "Results", "SimulationError",
    "sweep", "SweepError",
    "tunnel_test", "TunnelTest", "TunnelTestResult", "load_tunnel_test",
]

#: Names imported on first use (the tunnel test pulls in the whole studies layer).
_LAZY = {"tunnel_test": "cdpr_drake.studies.tunnel_test",
         "TunnelTest": "cdpr_drake.studies.tunnel_test",
         "TunnelTestResult": "cdpr_drake.studies.tunnel_test",
         "load_tunnel_test": "cdpr_drake.studies.tunnel_test"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'cdpr_drake' has no attribute {name!r}")
__version__ = "0.1.0"

"""The wind-tunnel test through the wires: pitch-pause polars and forced-oscillation derivatives
(docs/model.md §15). ``tunnel_test(test) -> TunnelTestResult``; ``write_tunnel_test(result,
folder)`` writes polar.csv or derivatives.json, summary.md and figures/."""

from cdpr_drake.studies.tunnel_test.config import (
    Reduction, Tare, TunnelTest, TunnelTestError, load_tunnel_test, shipped_tunnel_tests)
from cdpr_drake.studies.tunnel_test.run import TRUTH_SOURCES, TunnelTestResult, tunnel_test

__all__ = ["Reduction", "Tare", "TunnelTest", "TunnelTestError", "load_tunnel_test",
           "shipped_tunnel_tests", "TunnelTestResult", "tunnel_test", "TRUTH_SOURCES"]

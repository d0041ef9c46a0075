"""The model: the rig's geometry, statics, stiffness, tensions and loads as plain functions.

No Drake system lives here. A rig file becomes typed data (:mod:`.rig`); every physical law is
written once in :mod:`.formulas` (compiled with numba for float, run as is for AutoDiffXd through
:mod:`.scalars`); :mod:`.kinematics`, :mod:`.dynamics`, :mod:`.stiffness`, :mod:`.aero` and the
tension distributions in :mod:`.tension` build on them, and :mod:`.batch` evaluates them over
many poses at once. :mod:`.registry` is the one mechanism that swaps a block: the LeafSystems and
the tension criteria register their configs there, so it sits at the bottom. The blocks, the
batch analysis, the benchmark and the tests all call this layer.
"""

from cdpr_drake.model import scalars as _scalars  # noqa: F401,E402 -- first: numba's set-up

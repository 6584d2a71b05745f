"""phrod: port-Hamiltonian Cosserat rods to model, identify and control continuum robots.

The physics lives in the compiled C++ core, ``phrod._core``; this package adds orchestration,
analysis and plots. SI units throughout.
"""

from ._core import (
    BasePose,
    ClosedLoop,
    ClosedLoopOptions,
    Feedback,
    IdaPbcController,
    PiezoTube,
    Trajectory,
    ControllerParams,
    PiezoParams,
    RodParams,
    StaticsLoads,
    StaticsOptions,
    StaticsSolution,
    StaticsSolver,
)
from .statics import solve_statics

__version__ = "0.1.0"

__all__ = [
    "BasePose",
    "ClosedLoop",
    "ClosedLoopOptions",
    "Feedback",
    "IdaPbcController",
    "PiezoTube",
    "Trajectory",
    "ControllerParams",
    "PiezoParams",
    "RodParams",
    "StaticsLoads",
    "StaticsOptions",
    "StaticsSolution",
    "StaticsSolver",
    "solve_statics",
]

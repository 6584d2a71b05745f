"""phrod: port-Hamiltonian Cosserat rods to model, identify and control continuum robots.

The physics lives in the compiled C++ core, ``phrod._core``; this package adds orchestration,
analysis and plots. SI units throughout.
"""

from ._core import (
    BasePose,
    ClosedLoop,
    ClosedLoopOptions,
    ControllerParams,
    Feedback,
    IdaPbcController,
    PiezoParams,
    PiezoTube,
    RodParams,
    StaticsLoads,
    StaticsOptions,
    StaticsSolution,
    StaticsSolver,
    Trajectory,
)
from .analysis.state_space import LinearModel, linearize
from .model.statics import solve_statics
from .robot import Robot, RobotFileError
from .version import VERSION

__version__ = VERSION

__all__ = [
    "BasePose",
    "ClosedLoop",
    "ClosedLoopOptions",
    "ControllerParams",
    "Feedback",
    "IdaPbcController",
    "LinearModel",
    "PiezoParams",
    "PiezoTube",
    "Robot",
    "RobotFileError",
    "RodParams",
    "StaticsLoads",
    "StaticsOptions",
    "StaticsSolution",
    "StaticsSolver",
    "Trajectory",
    "linearize",
    "solve_statics",
]

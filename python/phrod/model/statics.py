"""Static equilibrium of a Cosserat rod: a convenience front-end and its figure.

The solver is the C++ ``StaticsSolver`` (shooting method on thesis eq. 17 with zero time
derivatives); this module only assembles its inputs and draws its result.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from .. import _core
from ..io import save_figure

__all__ = ["plot_centreline", "solve_statics"]


def solve_statics(
    rod: _core.RodParams,
    *,
    tip_force: Sequence[float] = (0.0, 0.0, 0.0),
    tip_moment: Sequence[float] = (0.0, 0.0, 0.0),
    gravity: Sequence[float] = (0.0, 0.0, 0.0),
    distributed_force: Sequence[float] = (0.0, 0.0, 0.0),
    points: int = 100,
    base: Optional[_core.BasePose] = None,
) -> _core.StaticsSolution:
    """Equilibrium of ``rod`` clamped at ``base`` (default: origin, axis along +z).

    Args:
        tip_force: F_tip, N, global frame.
        tip_moment: M_tip, N m.
        gravity: g, m/s^2 (distributed force rho A g).
        distributed_force: additional f, N/m.
        points: grid points along s, both ends included.

    Raises:
        ValueError: invalid rod, loads or options (the message names the parameter).
        RuntimeError: Newton's method did not converge (with residual and iterations).
    """
    loads = _core.StaticsLoads(
        tip_force=np.asarray(tip_force, dtype=float),
        tip_moment=np.asarray(tip_moment, dtype=float),
        gravity=np.asarray(gravity, dtype=float),
        distributed_force=np.asarray(distributed_force, dtype=float),
    )
    solver = _core.StaticsSolver(rod, _core.StaticsOptions(points=points))
    return solver.solve(loads, base if base is not None else _core.BasePose())


def plot_centreline(solution: _core.StaticsSolution, path, *, title: str = "") -> None:
    """Draw the deformed centreline in its two side views (x-z and y-z), lengths in mm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    position_mm = np.asarray(solution.position) * 1e3
    figure, (side_xz, side_yz) = plt.subplots(1, 2, figsize=(9, 4.5), constrained_layout=True)
    for axes, lateral, label in ((side_xz, 0, "x"), (side_yz, 1, "y")):
        axes.plot(position_mm[:, lateral], position_mm[:, 2], "-", color="C0", label="deformed")
        axes.plot(
            np.zeros_like(position_mm[:, 2]),
            np.asarray(solution.arclength) * 1e3,
            "--",
            color="0.6",
            label="undeformed",
        )
        axes.plot(position_mm[-1, lateral], position_mm[-1, 2], "o", color="C3", label="tip")
        axes.set_xlabel(f"{label} (mm)")
        axes.set_ylabel("z (mm)")
        axes.set_aspect("equal", adjustable="datalim")
        axes.grid(True, alpha=0.3)
        axes.set_title(f"{label}-z view")
        axes.legend(loc="best")
    figure.suptitle(title or "Cosserat rod statics: deformed centreline")
    save_figure(figure, path)
    plt.close(figure)

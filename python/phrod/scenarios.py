"""Scenarios for sweeps: module-level functions ``case -> metrics`` (picklable, so any worker
process or Dask worker can run them). Each takes a plain dict of inputs and returns a plain
dict of numbers; a scenario raises on failure and the sweep records the error.
"""

from __future__ import annotations

from typing import Any, Dict

from . import _core, identification

__all__ = ["SCENARIOS", "identify_piezo"]


def identify_piezo(case: Dict[str, Any]) -> Dict[str, float]:
    """Multi-start identification of the tube: a synthetic 200 V step (seed ``seed``, noise
    ``noise_um``) fitted from the start ``stiffness0``, ``damping0``, ``force_factor0``."""
    record = identification.synthesize_piezo_step(
        seed=int(case.get("seed", 0)), noise_std=float(case.get("noise_um", 0.02)) * 1e-6)
    start = _core.PiezoParams(stiffness=case["stiffness0"], damping=case["damping0"],
                              force_factor=case["force_factor0"])
    result = identification.fit_piezo(record, initial=start)
    metrics = {f"fit_{name}": value for name, value in result.parameters.items()}
    metrics.update({f"se_{name}": value for name, value in result.standard_errors.items()})
    metrics["nrmse"] = result.nrmse[record.source]
    metrics["evaluations"] = result.evaluations
    return metrics


#: Scenario name (as on the command line) to function.
SCENARIOS = {
    "identify-piezo": identify_piezo,
}

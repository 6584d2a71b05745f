"""Figures of fits: measured against fitted, and the residuals (thesis Figs. 20, 21, 24)."""

from __future__ import annotations

from typing import Sequence

from ..io import save_figure
from ..records import Record
from .fits import PARAMETER_UNITS


def plot_fit(result, records: Sequence[Record], path, *, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (signals, residuals) = plt.subplots(
        2, 1, figsize=(9, 6.5), sharex=True, constrained_layout=True,
        gridspec_kw={"height_ratios": [3, 1.4]})
    for index, record in enumerate(records):
        fitted = result.fitted[record.source]
        colour = f"C{index}"
        role = "fit" if index == 0 else "validation"
        signals.plot(record.time, record.displacement * 1e6, ".", color=colour, markersize=2,
                     alpha=0.5, label=f"measured ({role}): {record.source}")
        signals.plot(record.time, fitted * 1e6, "-", color=colour, linewidth=1.2,
                     label=f"model, NRMSE {result.nrmse[record.source]:.2e}")
        residuals.plot(record.time, (record.displacement - fitted) * 1e6, "-", color=colour,
                       linewidth=0.8)
    signals.set_ylabel(f"{records[0].axis} displacement (µm)")
    signals.set_title(title)
    signals.grid(True, alpha=0.3)
    signals.legend(loc="best", fontsize=8)
    residuals.set_xlabel("time (s)")
    residuals.set_ylabel("residual (µm)")
    residuals.grid(True, alpha=0.3)

    text = "\n".join(
        f"{name} = {value:.5g} ± {result.standard_errors[name]:.2g} "
        f"{PARAMETER_UNITS.get(name, '')}"
        + ("" if result.identifiable[name] else "  (not identifiable)")
        for name, value in result.parameters.items())
    signals.text(0.99, 0.03, text, transform=signals.transAxes, ha="right", va="bottom",
                 fontsize=8, bbox=dict(facecolor="white", alpha=0.8, edgecolor="0.8"))
    save_figure(figure, path)
    plt.close(figure)

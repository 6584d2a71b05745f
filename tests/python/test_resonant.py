"""Resonant spiral scanning (phrod.resonant, `phrod scan resonant`).

References: the Euler-Bernoulli first bending frequency of the clamped fibre (closed form,
computed here), the peak of the x-axis transfer of phrod.feedforward (a different code path
from the eigenvalues), the desired envelope r(t) (closed form), and a free ring-down without
the braking reference (the contrast that shows the braking does the work).
"""

import csv
import json

import numpy as np
import pytest

from phrod import _core, controllers
from phrod.analysis import linearization
from phrod.cli import main
from phrod.scenarios import feedforward, resonant

ELEMENTS = 10


@pytest.fixture(scope="module")
def scans():
    """Default resonant scans (R = 10 µm, 0.5 s, 5 braking periods) on n = 10."""
    return {name: resonant.run_resonant(name, elements=ELEMENTS)
            for name in ("ida-pbc", "collocated", "observer")}


def test_resonant_frequency_is_the_first_bending_mode(scans):
    # Euler-Bernoulli, clamped-free, Table 5 fibre: f1 = (1.8751^2 / (2 pi L^2)) sqrt(EI / rho A).
    length, modulus, radius, density = 0.05, 9e9, 126e-6, 1930.0
    beam = 1.8751040687 ** 2 / (2 * np.pi * length ** 2) * np.sqrt(
        modulus * radius ** 2 / (4 * density))
    assert beam == pytest.approx(30.45, abs=0.01)
    # The collocated loop holds the base almost clamped (tube 1 g, fibre 5 µg): the open structure.
    assert scans["collocated"].frequency_hz == pytest.approx(beam, rel=0.02)
    for name in ("ida-pbc", "collocated"):
        controller = controllers.CONTROLLERS[name]
        feedback, gains = controller.feedback, controller.gains
        loop = controllers.make_loop(*gains, elements=ELEMENTS, feedback=feedback)
        frequencies = np.arange(25.0, 35.0, 0.002)
        gain = np.abs(linearization.tip_transfer(loop, frequencies))
        # The scan runs where the loop's own transfer peaks (resolution of the grid + the
        # peak's shift zeta^2 f, 0.01 Hz).
        assert scans[name].frequency_hz == pytest.approx(frequencies[np.argmax(gain)], abs=0.03)
        # ... which is also a resonance: |T| well above 1 (lightly damped mode).
        assert gain.max() > 2.0


def test_the_tip_follows_the_spiral_envelope(scans):
    for name, result in scans.items():
        metrics = resonant.resonant_metrics(result)
        run = result.run
        assert metrics["turns"] == pytest.approx(result.frequency_hz * 0.5)
        assert metrics["turns"] > 14  # 30 turns/s against the thesis spiral's 3 turns/s
        # Independent radius: |tip| against the closed-form envelope r(t) = R t' / T_s.
        local = run.time - result.start
        ramp = (local > 0.05) & (local < result.scan_time - 0.05)
        radius = np.linalg.norm(run.tip[ramp], axis=1)
        envelope = result.radius * local[ramp] / result.scan_time
        # Bound: 0.05 % of R away from the envelope's two corners (measured 0.01-0.02 %: the
        # linearised inversion is exact for the linear plant, 10 µm is linear), and 0.5 % over
        # the whole scan (measured 0.19-0.21 %, at the corners, whose spectrum reaches above
        # the inversion's cut-off at 1.5 f_r).
        assert np.max(np.abs(radius - envelope)) < 5e-4 * result.radius, name
        assert metrics["max_radius_error_fraction"] < 5e-3, name
        assert metrics["max_tangential_error_fraction"] < 5e-3, name
        assert metrics["peak_voltage_V"] < resonant.VOLTAGE_LIMIT


def test_one_axis_inversion_misses_the_other_planes_damping():
    # The fibre's identified damping differs between its bending planes (Table 6): inverting
    # the x transfer on both axes (feedforward.shaped_reference) leaves a large radius error at
    # resonance; the 2 x 2 inversion removes it. Linear check in the nonlinear simulation.
    controller = controllers.CONTROLLERS["collocated"]
    feedback, gains = controller.feedback, controller.gains
    loop = controllers.make_loop(*gains, elements=ELEMENTS, feedback=feedback)
    frequency, _ = resonant.first_lateral_mode(loop)
    times = np.arange(0.0, 0.9 + 5e-4, 1e-3)
    path, envelope, _ = resonant.resonant_path(times, frequency_hz=frequency, radius=1e-6,
                                               scan_time=0.5, brake_time=5 / frequency,
                                               start=0.2)
    errors = []
    for reference in (feedforward.shaped_reference(loop, times, path, cutoff_hz=1.5 * frequency),
                      feedforward.shaped_reference_2d(loop, times, path, 1.5 * frequency)):
        run = _core.simulate_closed_loop(loop, _core.Trajectory.from_samples(
            times, reference, _core.Interpolation.CUBIC), times[-1], output_dt=1e-3, rtol=1e-8)
        errors.append(np.max(np.abs(np.linalg.norm(np.asarray(run.tip)[:, :2], axis=1) -
                                    envelope)) / 1e-6)
    assert errors[0] > 0.05  # measured 0.16
    assert errors[1] < 5e-3  # measured 0.0019


def test_braking_leaves_the_tip_at_rest(scans):
    for name, result in scans.items():
        # Measured 2.5e-5 to 1.3e-4 of R one period after the braking ends.
        assert resonant.resonant_metrics(result)["residual_fraction"] < 1e-3, name
    # Contrast: the same reference cut to zero when the scan ends (no braking): the lightly
    # damped mode rings, decaying at zeta omega = 3.4 1/s, so over the same window the tip is
    # still far from rest.
    result = scans["collocated"]
    run = result.run
    end = result.start + result.scan_time
    reference = np.where((run.time > end)[:, None], 0.0, run.reference)
    controller = controllers.CONTROLLERS["collocated"]
    feedback, gains = controller.feedback, controller.gains
    loop = controllers.make_loop(*gains, elements=ELEMENTS, feedback=feedback)
    free = _core.simulate_closed_loop(loop, _core.Trajectory.from_samples(
        run.time, reference, _core.Interpolation.CUBIC), run.time[-1], output_dt=1e-3)
    window = np.asarray(free.time) > end + result.brake_time + 1 / result.frequency_hz
    residual = np.max(np.linalg.norm(np.asarray(free.tip)[window, :2], axis=1))
    assert residual > 0.1 * result.radius


def test_the_observer_damps_the_resonance_and_needs_more_voltage(scans):
    observer = resonant.resonant_metrics(scans["observer"])
    collocated = resonant.resonant_metrics(scans["collocated"])
    assert observer["damping_ratio"] > 10 * collocated["damping_ratio"]
    assert observer["transfer_gain_at_resonance"] < 1.5 < collocated["transfer_gain_at_resonance"]
    # Measured 30.4 V against 22.0 V.
    assert observer["peak_voltage_V"] > 1.2 * collocated["peak_voltage_V"]


def test_bad_input_is_rejected():
    with pytest.raises(ValueError, match="scan_time"):
        resonant.run_resonant("collocated", scan_time=0.0, elements=4)
    with pytest.raises(ValueError, match="controller"):
        resonant.run_resonant("nope", elements=4)


def test_resonant_command_writes_figure_csv_and_json(tmp_path, capsys):
    figure, series, summary = tmp_path / "r.png", tmp_path / "r.csv", tmp_path / "r.json"
    assert main(["scan", "resonant", "--elements", "8", "--scan-time", "0.2", "--json",
                 "--plot", str(figure), "--csv", str(series), "--summary", str(summary)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(summary.read_text()) == printed
    loop = controllers.make_loop(*controllers.COLLOCATED_GAINS, elements=8, feedback="actuator")
    assert printed["frequency_hz"] == pytest.approx(resonant.first_lateral_mode(loop)[0])
    assert printed["controller"] == "collocated" and printed["within_voltage_limit"]
    with open(series) as stream:
        rows = list(csv.reader(stream))
    assert rows[0][:3] == ["t_s", "tip_x_um", "tip_y_um"]
    assert float(rows[-1][0]) == pytest.approx(0.2 + 0.2 + 5 / printed["frequency_hz"] + 0.3,
                                               abs=2e-3)
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Atomic writers: no temporary file left next to the results (each result file has its
    # provenance beside it, docs/model.md "Robot files").
    assert sorted(path.name for path in tmp_path.iterdir()) == [
        "r.csv", "r.csv.provenance.json", "r.json", "r.json.provenance.json", "r.png"]

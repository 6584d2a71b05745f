"""The two rod models agree (thesis Figs. 13/14 against Fig. 8): the steel rod released from
0.5 N, port-Hamiltonian (n = 20, implicit midpoint) against classic Cosserat (40 points,
BDF-alpha), with and without gravity."""

import numpy as np
import pytest

from phrod import _core, analysis, cosserat_dynamics, phs_rod

STEEL = _core.RodParams.steel()


def relative_rms(reference_time, reference, time, signal, until):
    resampled = np.interp(reference_time, time, signal)
    window = reference_time <= until
    amplitude = 0.5 * (reference.max() - reference.min())
    return np.sqrt(np.mean((resampled[window] - reference[window]) ** 2)) / amplitude


@pytest.mark.parametrize("gravity", [(0.0, 0.0, 0.0), (-9.81, 0.0, 0.0)])
def test_first_frequency_and_initial_tip_agree(gravity):
    phs = phs_rod.simulate_release(STEEL, [0.5, 0, 0], 1.5, elements=20, integrator="midpoint",
                                   damping="none", gravity=gravity, output_dt=5e-4)
    classic = cosserat_dynamics.simulate_release(STEEL, [0.5, 0, 0], 1.5, points=40,
                                                 gravity=gravity)
    f_phs = analysis.first_frequency(phs.time, phs.tip_position[:, 0])
    f_classic = analysis.first_frequency(classic.time, classic.tip_position[:, 0])
    assert f_phs == pytest.approx(f_classic, rel=0.01)  # measured 2.8e-3
    np.testing.assert_allclose(phs.tip_position[0], classic.tip_position[0], rtol=2e-3,
                               atol=1e-6)


def test_trajectories_converge_to_each_other_as_the_classic_step_shrinks():
    # The discrepancy is dominated by the classic model's BDF-alpha period error and numerical
    # damping at dt = 2 ms (measured RMS over 1.5 s: 15 % of the amplitude; 8.1 % at 1 ms):
    # halving its step must bring the two models closer.
    phs = phs_rod.simulate_release(STEEL, [0.5, 0, 0], 1.5, elements=20, integrator="midpoint",
                                   damping="none", output_dt=5e-4)
    errors = []
    for dt in (2e-3, 1e-3):
        classic = cosserat_dynamics.simulate_release(STEEL, [0.5, 0, 0], 1.5, points=40, dt=dt)
        errors.append(relative_rms(classic.time, classic.tip_position[:, 0], phs.time,
                                   phs.tip_position[:, 0], until=1.5))
    assert errors[1] < 0.65 * errors[0], errors
    assert errors[1] < 0.10, errors

"""The two rod models agree (thesis Figs. 13/14 against Fig. 8): the steel rod released from
0.5 N, port-Hamiltonian (n = 20, implicit midpoint) against classic Cosserat (40 points,
BDF-alpha), with and without gravity."""

import numpy as np
import pytest

from phrod import _core, analysis
from phrod.model import cosserat_dynamics, phs_rod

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


def classic_reference(gravity):
    """The classic solver converged in time: 40 points, alpha -0.45, dt 0.25 and 0.125 ms
    (multiple shooting, chosen automatically: single shooting fails below dt ~0.5 ms).

    Two corrections of its own time error, both tested below: (1) BDF-alpha applies the
    released load at the new time level, which acts like a release at t = dt/2 (an O(dt) phase
    lag, measured: the fitted phase of the first mode is -pi f dt), so each run's time axis is
    shifted by -dt/2; (2) the remaining error is second order, so Richardson's
    x(dt/2) + (x(dt/2) - x(dt)) / 3 removes its leading term."""
    runs = {}
    for dt in (2.5e-4, 1.25e-4):
        runs[dt] = cosserat_dynamics.simulate_release(STEEL, [0.5, 0, 0], 1.5, points=40, dt=dt,
                                                      alpha=-0.45, gravity=gravity)
    fine, coarse = runs[1.25e-4], runs[2.5e-4]
    time = fine.time
    shifted_fine = np.interp(time, fine.time - 0.5 * 1.25e-4, fine.tip_position[:, 0])
    shifted_coarse = np.interp(time, coarse.time - 0.5 * 2.5e-4, coarse.tip_position[:, 0])
    plain_coarse = np.interp(time, coarse.time, coarse.tip_position[:, 0])
    amplitude = 0.5 * (shifted_fine.max() - shifted_fine.min())
    window = time <= 1.5 - 2.5e-4  # where the shifted runs have data
    shift_gain = (np.sqrt(np.mean((fine.tip_position[window, 0] - plain_coarse[window]) ** 2)),
                  np.sqrt(np.mean((shifted_fine[window] - shifted_coarse[window]) ** 2)))
    reference = shifted_fine + (shifted_fine - shifted_coarse) / 3.0
    own_error = np.sqrt(np.mean((shifted_fine[window] - reference[window]) ** 2)) / amplitude
    return time[window], reference[window], own_error, shift_gain, fine.stats


@pytest.mark.parametrize("gravity", [(0.0, 0.0, 0.0), (-9.81, 0.0, 0.0)])
def test_trajectories_agree_within_5_percent_against_the_converged_classic_solver(gravity):
    # Issue 4: the steel release, the same loads in both models, tip trajectory within 5 % (RMS
    # over 1.5 s relative to the amplitude) at n = 20 and tighter as n grows. Measured without
    # gravity: n = 20 4.75 %, n = 40 1.32 % (the port-Hamiltonian rod's own second-order grid
    # error: against its own n = 80/160 Richardson limit 4.75 % and 1.37 %); the classic
    # reference's own remaining error 0.21 %; the converged classic and port-Hamiltonian rods
    # differ by 0.32 %.
    time, reference, own_error, shift_gain, stats = classic_reference(gravity)
    assert stats["shooting_segments"] > 1  # dt 0.125 ms needs multiple shooting
    # The release-time correction makes the two classic steps agree better (measured: RMS
    # difference 2.4e-4 m plain, 2.0e-4 m shifted, with or without gravity).
    assert shift_gain[1] < 0.9 * shift_gain[0], shift_gain
    errors = {}
    for elements in (20, 40):
        phs = phs_rod.simulate_release(STEEL, [0.5, 0, 0], 1.5, elements=elements,
                                       integrator="midpoint", damping="none", gravity=gravity,
                                       output_dt=5e-4)
        errors[elements] = relative_rms(time, reference, phs.time, phs.tip_position[:, 0],
                                        until=1.5)
    assert own_error < 0.1 * errors[20], (own_error, errors)
    assert errors[20] < 0.05, errors
    assert errors[40] < 0.5 * errors[20], errors

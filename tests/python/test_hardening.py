"""Bad arguments to the public functions end in a ValueError that names the argument (issue 21,
items 4 and 7), never a silent default, a NaN or another exception."""

from __future__ import annotations

import math

import pytest

from phrod import _core
from phrod.analysis import stability
from phrod.cli import main
from phrod.scenarios import rig, scan


@pytest.mark.parametrize("duration", [0.0, -1.0, math.nan, math.inf])
def test_rig_refuses_a_duration_that_is_not_one(duration):
    with pytest.raises(ValueError, match="duration"):
        rig.run_rig("step", duration=duration, elements=4)


def test_rig_refuses_the_arguments_scan_refuses():
    with pytest.raises(ValueError, match="frequency_hz"):
        rig.run_rig("track", frequency_hz=-1.0, elements=4)
    for ease in (math.nan, 0.6):
        with pytest.raises(ValueError, match="ease"):
            rig.run_rig("spiral", ease=ease, elements=4)


def test_rig_command_duration_zero_is_a_usage_error(capsys):
    assert main(["rig", "step", "--duration", "0"]) == 2
    assert "duration" in capsys.readouterr().err


@pytest.mark.parametrize("horizon", [0.0, math.nan, -1.0])
def test_gain_map_refuses_a_horizon_that_is_not_one(horizon):
    with pytest.raises(ValueError, match="horizon"):
        stability.gain_map([1.0], [0.1], elements=4, horizon=horizon)


def test_margins_name_their_bad_arguments():
    with pytest.raises(ValueError, match="controller"):
        stability.stability_margins("foo", elements=4)
    with pytest.raises(ValueError, match="sample_rate_hz"):
        stability.sampled_data_eigenvalues("ida-pbc", elements=4, sample_rate_hz=0.0)


def test_run_spiral_refuses_a_negative_lead_in():
    with pytest.raises(ValueError, match="lead_in"):
        scan.run_spiral(duration=1.0, lead_in=-1.0, ease=0.1, elements=4)


def test_rod_and_tube_reprs_name_the_values_exactly():
    # Issue 21, item 12: 62.5 and 62.6 µm used to print alike, and the damping not at all.
    rod = _core.RodParams.fiber()
    rod.radius = 62.5e-6
    other = _core.RodParams.fiber()
    other.radius = 62.6e-6
    assert repr(rod) != repr(other)
    assert "radius=6.25e-05" in repr(rod)
    assert "Bse=diag(1.0883e-06, 9.9051e-07, 6.0282e-07)" in repr(rod)
    assert "Bbt=diag(4.6677e-07, 3.4323e-07, 1.3407e-06)" in repr(rod)
    rod.shear_modulus = 3e9
    assert "shear_modulus=3000000000" in repr(rod)
    assert repr(_core.PiezoParams()) == ("PiezoParams(mass=0.001, stiffness=27.5713, "
                                         "damping=0.2821, force_factor=755700)")

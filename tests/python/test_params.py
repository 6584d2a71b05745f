"""Parameter structs from Python: presets, derived values, and validation of every field."""

import copy
import math

import numpy as np
import pytest

import phrod


def test_presets_carry_the_thesis_values():
    steel = phrod.RodParams.steel()
    assert (steel.length, steel.radius, steel.youngs_modulus, steel.density) == (
        0.4, 1.2e-3, 207e9, 8000.0)
    fiber = phrod.RodParams.fiber()
    assert (fiber.length, fiber.radius, fiber.youngs_modulus, fiber.density) == (
        0.05, 126e-6, 9e9, 1930.0)
    np.testing.assert_array_equal(np.diag(fiber.Bse), [1.0883e-6, 9.9051e-7, 6.0282e-7])
    np.testing.assert_array_equal(np.diag(fiber.Bbt), [4.6677e-7, 3.4323e-7, 1.3407e-6])
    tube = phrod.PiezoParams.pt230_94()
    assert (tube.mass, tube.stiffness, tube.damping) == (1e-3, 27.5713, 0.2821)
    assert tube.force_factor == pytest.approx(0.7557e6)
    assert list(phrod.ControllerParams.thesis_simulation().Kt) == [50.0, 50.0]
    assert list(phrod.ControllerParams.thesis_rig().Kt) == [500.0, 500.0]


def test_derived_quantities_follow_table_2():
    rod = phrod.RodParams(radius=1e-3, youngs_modulus=200e9, poisson_ratio=0.25,
                          shear_correction=1.0)
    area = math.pi * 1e-6
    second_moment = math.pi * 1e-12 / 4
    shear_modulus = 200e9 / 2.5
    assert rod.area == pytest.approx(area, rel=1e-15)
    np.testing.assert_allclose(np.diag(rod.Kse), [shear_modulus * area] * 2 + [200e9 * area])
    np.testing.assert_allclose(np.diag(rod.Kbt),
                               [200e9 * second_moment] * 2 + [shear_modulus * 2 * second_moment])
    np.testing.assert_allclose(np.diag(rod.area_moments), [second_moment] * 2 + [2 * second_moment])


GOOD_ROD = dict(length=0.05, radius=126e-6, youngs_modulus=9e9, density=1930.0)

INVALID_ROD_FIELDS = [
    ("length", 0.0), ("length", -1.0), ("length", float("nan")), ("length", float("inf")),
    ("radius", 0.0), ("radius", -1e-4), ("youngs_modulus", 0.0), ("youngs_modulus", float("nan")),
    ("poisson_ratio", 0.51), ("poisson_ratio", -1.0), ("shear_modulus", -5e9),
    ("density", 0.0), ("density", -1930.0), ("shear_correction", 0.0),
    ("v_star", [0.0, 0.0, 0.0]), ("v_star", [float("nan"), 0.0, 1.0]),
    ("u_star", [0.0, float("inf"), 0.0]),
    ("Bse", np.diag([-1e-6, 1e-6, 1e-6])), ("Bse", [[1e-6, 1e-7, 0], [0, 1e-6, 0], [0, 0, 1e-6]]),
    ("Bbt", np.diag([1e-6, 1e-6, float("nan")])),
    ("Bbt", [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # indefinite
]


@pytest.mark.parametrize("field,value", INVALID_ROD_FIELDS)
def test_rod_constructor_names_the_invalid_field(field, value):
    with pytest.raises(ValueError, match=f"RodParams.{field}"):
        phrod.RodParams(**{**GOOD_ROD, field: value})


@pytest.mark.parametrize("field,value", INVALID_ROD_FIELDS)
def test_rod_assignment_is_validated_and_rolled_back(field, value):
    rod = phrod.RodParams(**GOOD_ROD)
    before = copy.deepcopy(getattr(rod, field))
    with pytest.raises(ValueError, match=f"RodParams.{field}"):
        setattr(rod, field, value)
    after = getattr(rod, field)
    if before is None:
        assert after is None
    else:
        np.testing.assert_array_equal(np.asarray(after), np.asarray(before))


def test_error_message_gives_value_and_range():
    with pytest.raises(ValueError, match=r"RodParams.radius = -0.001 m is invalid: .*> 0"):
        phrod.RodParams(radius=-1e-3)


@pytest.mark.parametrize("field,value", [
    ("mass", 0.0), ("mass", float("nan")), ("stiffness", -1.0), ("stiffness", 0.0),
    ("damping", -0.1), ("damping", float("inf")), ("force_factor", 0.0),
])
def test_piezo_fields_are_validated(field, value):
    with pytest.raises(ValueError, match=f"PiezoParams.{field}"):
        phrod.PiezoParams(**{field: value})
    tube = phrod.PiezoParams()
    with pytest.raises(ValueError, match=f"PiezoParams.{field}"):
        setattr(tube, field, value)
    assert getattr(tube, field) == getattr(phrod.PiezoParams.pt230_94(), field)


@pytest.mark.parametrize("field,value,name", [
    ("Kt", [0.0, 50.0], "Kt\\[x\\]"), ("Kt", [50.0, float("nan")], "Kt\\[y\\]"),
    ("bt", [-1.0, 1.0], "bt\\[x\\]"),
])
def test_controller_gains_are_validated(field, value, name):
    with pytest.raises(ValueError, match=f"ControllerParams.{name}"):
        phrod.ControllerParams(**{field: value})


def test_unknown_preset_is_a_value_error():
    with pytest.raises(ValueError, match="steel"):
        phrod.RodParams.preset("copper")

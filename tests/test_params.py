"""QuadParams: presets, derived quantities and the errors for bad values."""

from __future__ import annotations

import math

import pytest

from quadsim.physics.params import PRESETS, QuadParams


def test_paper_preset_matches_section_vi(params):
    assert (params.m, params.Ixx, params.Iyy, params.Izz) == (0.468, 4.856e-3, 4.856e-3, 8.801e-3)
    assert (params.Ax, params.Ay, params.Az, params.Ar) == (0.3, 0.3, 0.25, 0.2)


def test_luukkonen_preset_differs_only_in_drag():
    paper, luuk = PRESETS["paper"], PRESETS["luukkonen"]
    assert (luuk.Ax, luuk.Ay, luuk.Az, luuk.Ar) == (0.25, 0.25, 0.25, 0.0)
    assert (luuk.m, luuk.k, luuk.b, luuk.L) == (paper.m, paper.k, paper.b, paper.L)


def test_hover_speed_balances_weight(params):
    assert 4 * params.k * params.hover_omega**2 == pytest.approx(params.m * params.g, rel=1e-12)
    assert 4 * params.thrust_max / (params.m * params.g) > 2  # documented thrust-to-weight choice


def test_every_field_documents_unit_and_source():
    for name, _, unit, source in QuadParams.describe():
        assert unit and source, name


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("m", 0.0, "QuadParams.m must be > 0"),
        ("m", -1.0, "QuadParams.m must be > 0"),
        ("Ixx", math.nan, "QuadParams.Ixx must be finite"),
        ("k", math.inf, "QuadParams.k must be finite"),
        ("Az", -0.1, "QuadParams.Az must be >= 0"),
        ("L", "0.2", "QuadParams.L must be a real number"),
        ("omega_max", 100.0, "QuadParams.omega_max must exceed the hover rotor speed"),
        ("omega_min", 2000.0, "QuadParams.omega_max must be > omega_min"),
        ("Ir", 0.01, "QuadParams.Ir must be <"),
        ("motor_tau", -0.01, "QuadParams.motor_tau must be >= 0"),
    ],
)
def test_bad_values_name_the_field_and_range(field, value, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        QuadParams.preset("paper", **{field: value})


def test_unknown_preset_and_field():
    with pytest.raises(ValueError, match=r"unknown vehicle preset 'nope'; allowed: \['luukkonen', 'paper'\]"):
        QuadParams.preset("nope")
    with pytest.raises(ValueError, match=r"unknown QuadParams field\(s\) \['mass'\]"):
        QuadParams.preset("paper", mass=1.0)


def test_frozen(params):
    with pytest.raises(AttributeError):
        params.m = 1.0  # type: ignore[misc]

"""Scenes: packaged cases load, bad keys/types/ranges are refused with a clear message, overrides, round trip."""
import math

import pytest

from granhydro.scene import (
    InitialKind,
    SceneError,
    Variables,
    load_scene,
    packaged_case,
    parse_scene,
    scene_to_toml,
)

CASES = ["hcs.toml", "shear_mode_1d.toml", "heat_mode_1d.toml", "cluster_2d.toml", "cluster_3d.toml", "default_cluster_2d.toml"]


@pytest.mark.parametrize("name", CASES)
def test_packaged_cases_load_and_document_themselves(name):
    text = packaged_case(name)
    assert text.startswith("#") and "Nondimensionalization" in text and "Shows" in text
    sc = load_scene(name)
    assert scene_to_toml(sc) and parse_scene(scene_to_toml(sc)) == sc  # resolved TOML round-trips


def test_defaults_and_lengths():
    sc = load_scene("cluster_2d.toml")
    assert sc.numerics.variables is Variables.SCALED and sc.initial.kind is InitialKind.NOISE
    lin = sc.linear()
    assert sc.box_sigma() == pytest.approx((4 * max(lin.L_perp_sigma, lin.L_par_sigma),) * 2)
    assert sc.domain.shape() == (128, 128)


@pytest.mark.parametrize(
    "override,match",
    [
        ("material.alpha=1.5", r"material.alpha = 1.5 is outside the valid range 0.0 < value <= 1.0"),
        ("material.phi=0.7", r"material.phi = 0.7 is outside"),
        ("material.closure=\"foo\"", r"closure = 'foo' is not a known closure"),
        ("material.phi_max=0.9", r"^material.phi_max = 0.9 is outside the valid range \(0, 0.55\] for the carnahan_starling"),
        ("numerics.cfl=-1", r"numerics.cfl = -1.0 is outside the valid range"),
        ("numerics.time_scheme=rk9", r"numerics.time_scheme = 'rk9' is not valid; valid values: ssprk3, ssprk2, euler"),
        ("numerics.bogus=1", r"numerics.bogus is not a known key; valid keys of \[numerics\]"),
        ("domain.cells=1.5", r"domain.cells\[0\] = 1.5 must be an integer"),
        ("domain.cells=[8, 8, 8]", r"domain.cells = \[8, 8, 8\] must have 1 or dimension = 2 entries"),
        ("initial.kind=\"shear\"", None),
        ("initial.fields=[\"v\"]", r"initial.fields"),
        ("output.vtk=3", r"output.vtk = 3 must be a boolean"),
        ("stop.scaled_time=0", r"stop.scaled_time = 0.0 is outside the valid range 0.0 < value"),
        ("bogus.key=1", r"bogus is not a known section"),
        ("nodot=1", r"must look like section.key=value"),
    ],
)
def test_bad_values_are_refused_with_key_value_and_range(override, match):
    if match is None:  # a valid override
        assert load_scene("cluster_2d.toml", [override]).initial.kind is InitialKind.SHEAR
        return
    with pytest.raises(SceneError, match=match):
        load_scene("cluster_2d.toml", [override])


def test_unknown_section_and_dsmc_section_is_kept():
    with pytest.raises(SceneError, match="not a known section"):
        parse_scene("[solver]\nx = 1\n")
    sc = parse_scene("[dsmc]\nparticles = 1000\n")
    assert sc.extensions == {"dsmc": {"particles": 1000}}
    assert "[dsmc]" in scene_to_toml(sc)


def test_critical_length_units_undefined_when_elastic():
    with pytest.raises(SceneError, match="length_unit = 'L_perp' is undefined"):
        parse_scene("[material]\nalpha = 1.0\n[domain]\nlength_unit = \"L_perp\"\n")  # refused at load


def test_overrides_parse_toml_values_and_inf():
    sc = load_scene("heat_mode_1d.toml", ["stop.wall_time=inf", "domain.cells=48", "numerics.variables=physical"])
    assert math.isinf(sc.stop.wall_time) and sc.domain.shape() == (48,) and sc.numerics.variables is Variables.PHYSICAL


def test_mode_direction_must_be_resolved():
    with pytest.raises(SceneError, match="initial.direction = 'y' is not a resolved axis"):
        load_scene("heat_mode_1d.toml", ["initial.direction=y"])
    with pytest.raises(SceneError, match="must differ"):
        load_scene("shear_mode_1d.toml", ["initial.component=x"])


def test_a_mode_the_grid_cannot_hold_is_refused():
    """A mode at or above the grid's Nyquist index would alias onto a lower one (its linear-theory rate then
    belongs to a k the grid does not carry): refused with the valid range; the largest valid one loads."""
    with pytest.raises(SceneError, match=r"initial.mode = 8 along x .*domain.cells = 16 there\); valid range 1 <= mode <= 7"):
        load_scene("shear_mode_1d.toml", ["domain.cells=16", "initial.mode=8"])
    assert load_scene("shear_mode_1d.toml", ["domain.cells=16", "initial.mode=7"]).initial.mode == 7

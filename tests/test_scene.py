"""Scenes: schema, validation rules, round trips, overrides, the reference README."""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mfemcontact.errors import InputError
from mfemcontact.io.scene import (
    ELASTIC_CONSTANTS, GEOMETRY_FOR_KIND, KINDS, SECTION_NAMES, SECTIONS, Material, Scene,
    default_scene, load_scene, parse_override, scene_from_dict, section_keys,
)
from mfemcontact.io.scene_text import format_options, scene_to_toml, schema_markdown
from mfemcontact.io.toml_text import dict_to_toml

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).parent.parent
SPHERE = DATA / "sphere_shear.toml"
BLOCK = DATA / "block_mesh.toml"
MESH = DATA / "one_hex.mesh"

FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def raises_field(d, field, base_dir=None, match=None) -> InputError:
    """scene_from_dict(d) raises an InputError naming ``field``."""
    with pytest.raises(InputError) as info:
        scene_from_dict(d, base_dir=base_dir)
    err = info.value
    assert field in str(err), (field, str(err))
    assert err.field.startswith(field), (field, err.field)
    if match:
        assert re.search(match, str(err)), str(err)
    return err


def contact(**sections) -> dict:
    d = {"scene": {"kind": "contact"}}
    for sec, body in sections.items():
        d.setdefault(sec, {}).update(body)
    return d


# --------------------------------------------------------------------------- examples


def test_example_sphere_scene():
    s = load_scene(SPHERE)
    assert s.name == "sphere_shear_P0.27_neohookean" and s.kind == "contact"
    assert s.geometry.type == "sphere_cap" and s.geometry.symmetry == "half_y"
    assert s.material.E == 1.8e6 and s.material.nu == 0.49
    assert s.material.mu == pytest.approx(1.8e6 / 2.98)
    assert s.material.kappa == pytest.approx(1.8e6 / (3 * 0.02))
    assert s.material.mu1 == s.material.mu and s.material.mu2 == 0.0
    assert s.effects.friction == "tresca" and s.effects.shear_strength == 0.41e6
    assert s.loading.normal_load == 0.27 and s.output.snapshots_d == (0.0, 0.5e-3, 1.0e-3)
    assert s.needs_contact and s.needs_friction and s.needs_regularisation
    aH = (3 * 0.27 * 9.42e-3 / (16 * s.material.mu)) ** (1 / 3)
    assert s.hertz_radius == pytest.approx(aH) and s.rim_radius == s.hertz_radius
    assert s.geometry.cap_base_radius == pytest.approx(math.sqrt(2 * 9.42 * 2 - 4) * 1e-3)
    assert s.warnings() == []


def test_example_block_scene_with_mesh_file():
    s = load_scene(BLOCK)
    assert s.name == "block_mesh"  # from the file name
    assert s.geometry.file == str(MESH.resolve())
    assert s.material.model == "mooney-rivlin"
    assert s.material.mu == 0.6e6 and s.material.kappa == 30e6
    assert s.material.mu2 == pytest.approx(0.3e6) and s.material.mu1 == pytest.approx(0.3e6)
    assert s.discretisation.order == 2 and s.discretisation.locking == "none"
    assert s.geometry.symmetry == "none"
    assert not s.needs_contact and not s.needs_friction and not s.needs_regularisation
    assert s.effects.friction == "none" and s.effects.contact is False
    assert s.hertz_radius is None and s.rim_radius is None


def test_kind_defaults():
    c, h, b = (default_scene(k) for k in KINDS)
    assert (c.geometry.type, h.geometry.type, b.geometry.type) == (
        "sphere_cap", "halfspace_cylinder", "box")
    assert c.needs_contact and not h.needs_contact and not b.needs_contact
    assert c.effects.friction == "tresca" and h.effects.friction == "none"
    assert h.geometry.symmetry == "half_y" and b.geometry.symmetry == "none"
    assert h.rim_radius == h.geometry.load_radius
    assert h.loading.traction_ratios == (0.1, 0.2, 0.4, 0.66)
    assert b.loading.top_displacement == (0.0, 0.0, -1e-3)
    # theory.md section 1 reference values
    assert c.geometry.cylinder_radius == 15e-3 and c.geometry.cap_radius == 9.42e-3
    assert c.material.mu == pytest.approx(0.604e6, rel=1e-3)
    assert c.effects.regularisation_time == 0.2


def test_frozen():
    s = default_scene()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.material.model = "linear"
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.loading = None
    assert hash(s) == hash(default_scene())


# --------------------------------------------------------------------------- effects


@pytest.mark.parametrize("friction, needs_f", [("none", False), ("tresca", True),
                                               ("coulomb-orowan", True), ("coulomb", True)])
@pytest.mark.parametrize("reg", [True, False])
def test_needs_properties(friction, needs_f, reg):
    s = scene_from_dict(contact(effects={"friction": friction, "regularisation": reg}))
    assert s.needs_contact
    assert s.needs_friction is needs_f
    assert s.needs_regularisation is (needs_f and reg)


def test_regularisation_default_follows_friction():
    assert scene_from_dict(contact(effects={"friction": "none"})).effects.regularisation is False
    assert scene_from_dict(contact()).effects.regularisation is True


# --------------------------------------------------------------------------- material


def test_elastic_pairs_agree():
    ref = Material.from_constants(E=1.8e6, nu=0.49)
    vals = {n: getattr(ref, n) for n in ELASTIC_CONSTANTS}
    for i, a in enumerate(ELASTIC_CONSTANTS):
        for b in ELASTIC_CONSTANTS[i + 1:]:
            s = scene_from_dict(contact(material={a: vals[a], b: vals[b]}))
            for n in ELASTIC_CONSTANTS:
                assert getattr(s.material, n) == pytest.approx(vals[n], rel=1e-10), (a, b, n)
            assert s.material.given == (a, b)
            assert s.material.lame_lambda == pytest.approx(vals["kappa"] - 2 * vals["mu"] / 3)


def test_elastic_defaults_when_none_given():
    s = scene_from_dict(contact(material={"model": "linear"}))
    assert (s.material.E, s.material.nu) == (1.8e6, 0.49)
    assert s.effects.finite_strain is False  # forced default for linear


@pytest.mark.parametrize("consts, field", [
    ({"E": 1.8e6}, "material.E"),
    ({"mu": 6e5}, "material.mu"),
    ({"E": 1.8e6, "nu": 0.49, "mu": 6e5}, "material.mu"),
    ({"E": 1.8e6, "nu": 0.49, "mu": 6e5, "kappa": 3e7}, "material.kappa"),
])
def test_not_exactly_two_constants(consts, field):
    raises_field(contact(material=consts), field, match="exactly two")


@pytest.mark.parametrize("consts, field", [
    ({"E": 1.8e6, "nu": 0.5}, "material.nu"),
    ({"E": 1.8e6, "nu": 0.6}, "material.nu"),
    ({"E": 1.8e6, "nu": -1.0}, "material.nu"),
    ({"E": 0.0, "nu": 0.3}, "material.E"),
    ({"E": -1.0, "nu": 0.3}, "material.E"),
    ({"mu": 0, "kappa": 1e6}, "material.mu"),
    ({"mu": 1e6, "kappa": -1e6}, "material.kappa"),
    ({"E": 3e6, "mu": 1e6}, "material.E"),      # nu = 0.5
    ({"E": 9e6, "kappa": 1e6}, "material.E"),   # nu = -1
    ({"E": True, "nu": 0.3}, "material.E"),     # bool is not a number
    ({"E": "1.8e6", "nu": 0.3}, "material.E"),
    ({"E": 1e308, "nu": 0.4999}, "material.E"),  # kappa overflows
])
def test_bad_elastic_constants(consts, field):
    raises_field(contact(material=consts), field)


def test_mooney_rivlin_fraction():
    s = scene_from_dict(contact(material={"model": "mooney-rivlin", "mu": 6e5, "nu": 0.49,
                                          "mu2_fraction": 0.25}))
    assert s.material.mu2 == pytest.approx(1.5e5) and s.material.mu1 == pytest.approx(4.5e5)
    raises_field(contact(material={"model": "mooney-rivlin", "mu2_fraction": 1.0}),
                 "material.mu2_fraction")
    raises_field(contact(material={"model": "neo-hooke"}), "material.model",
                 match="did you mean 'neo-hookean'")


def test_material_from_constants_direct():
    m = Material.from_constants("linear", kappa=3e7, mu=6e5)
    assert m.constants == (("mu", 6e5), ("kappa", 3e7))  # canonical order
    assert m == Material(model="linear", constants={"kappa": 3e7, "mu": 6e5})
    with pytest.raises(InputError, match="material.G"):
        Material.from_constants(G=1.0, nu=0.3)


# --------------------------------------------------------------------------- rules


def test_unknown_section_and_keys():
    raises_field({"geometri": {}}, "geometri", match="did you mean 'geometry'")
    raises_field({"effects": {"shear_strenght": 1e5}}, "effects.shear_strenght",
                 match="did you mean 'shear_strength'")
    raises_field({"loading": {"order": 2}}, "loading.order",
                 match=r"discretisation\.order")
    raises_field({"name": "x"}, "name", match=r"scene\.name")
    raises_field({"geometry": 3}, "geometry", match="table")
    raises_field([1, 2], "scene")


@pytest.mark.parametrize("sec, key, value", [
    ("discretisation", "order", 0), ("discretisation", "order", 4),
    ("discretisation", "order", 1.0), ("discretisation", "order", True),
    ("discretisation", "refine_uniform", -1),
    ("loading", "normal_load", 0.0), ("loading", "normal_load", -0.27),
    ("loading", "normal_load", "0.27"), ("loading", "normal_load", True),
    ("loading", "normal_load", math.nan), ("loading", "normal_load", math.inf),
    ("loading", "normal_load", 10 ** 400),
    ("loading", "normal_steps", 0), ("loading", "approach", "slip"),
    ("effects", "contact", 1), ("effects", "friction", "Coulomb "),
    ("effects", "shear_strength", 0), ("effects", "regularisation_time", -0.2),
    ("geometry", "cap_radius", 0), ("geometry", "symmetry", "half_x"),
    ("solver", "step_cut", 1.0), ("solver", "step_growth", 0.9),
    ("solver", "newton_rtol", 1.0), ("solver", "linear_solver", "lu"),
    ("output", "every", 0), ("output", "snapshots_d", 1e-3),
    ("output", "snapshots_d", [1e-3, "a"]), ("output", "snapshots_d", [-1e-3]),
    ("scene", "kind", "contacts"), ("scene", "name", "with space"), ("scene", "name", ""),
    ("scene", "name", 3),
])
def test_bad_values(sec, key, value):
    raises_field({sec: {key: value}}, f"{sec}.{key}")


def test_int_accepted_for_float():
    s = scene_from_dict(contact(effects={"friction": "coulomb", "friction_coefficient": 10}))
    assert s.effects.friction_coefficient == 10.0
    assert isinstance(s.effects.friction_coefficient, float)


def test_friction_without_contact():
    raises_field({"scene": {"kind": "block"}, "effects": {"friction": "tresca"}},
                 "effects.friction", match="contact")
    raises_field({"effects": {"contact": False, "friction": "coulomb"}}, "effects.friction")


def test_contact_must_match_kind():
    raises_field({"effects": {"contact": False}}, "effects.contact")
    raises_field({"scene": {"kind": "halfspace"}, "effects": {"contact": True}},
                 "effects.contact")


def test_linear_and_finite_strain():
    raises_field({"material": {"model": "linear"}, "effects": {"finite_strain": True}},
                 "effects.finite_strain", match="linear")
    raises_field({"effects": {"finite_strain": False}}, "effects.finite_strain")
    s = scene_from_dict({"material": {"model": "linear"}, "effects": {"finite_strain": False}})
    assert s.effects.finite_strain is False


def test_time_steps():
    raises_field({"loading": {"dt_min": 0.5, "dt_initial": 0.2}}, "loading.dt_min",
                 match="dt_initial")
    raises_field({"loading": {"dt_initial": 2.0, "dt_max": 1.0}}, "loading.dt_initial",
                 match="dt_max")
    scene_from_dict({"loading": {"dt_min": 0.2, "dt_initial": 0.2, "dt_max": 0.2}})


def test_discretisation_rules():
    assert scene_from_dict({"discretisation": {"order": 3}}).discretisation.locking == "none"
    assert scene_from_dict({}).discretisation.locking == "fbar"
    raises_field({"discretisation": {"order": 2, "locking": "fbar"}},
                 "discretisation.locking", match="order 1")
    raises_field({"discretisation": {"element_size": 1e-3, "rim_element_size": 2e-3}},
                 "discretisation.rim_element_size")
    raises_field({"discretisation": {"rim_refine_factor": 1.0}},
                 "discretisation.rim_refine_factor")


def test_geometry_rules(tmp_path):
    raises_field({"geometry": {"cap_radius": 1e-3, "cap_height": 2e-3}}, "geometry.cap_height")
    raises_field({"geometry": {"cylinder_radius": 5e-3}}, "geometry.cylinder_radius",
                 match="base radius")
    raises_field({"geometry": {"type": "halfspace_cylinder"}}, "geometry.type",
                 match="contact")
    raises_field({"scene": {"kind": "halfspace"}, "geometry": {"type": "box"}},
                 "geometry.type")
    # irrelevant geometry fields are accepted (and ignored) ...
    s = scene_from_dict({"geometry": {"lx": 1.0}})
    assert any("geometry.lx" in w for w in s.warnings())
    # ... but still type-checked
    raises_field({"geometry": {"lx": "1"}}, "geometry.lx")


def test_mesh_file(tmp_path):
    mesh = {"type": "mesh_file"}
    raises_field({"geometry": mesh}, "geometry.file", match="required")
    raises_field({"geometry": {**mesh, "file": "nope.mesh"}}, "geometry.file",
                 base_dir=tmp_path, match="no such file")
    raises_field({"geometry": {**mesh, "file": "x.stl"}}, "geometry.file", match=".mesh")
    raises_field({"geometry": {**mesh, "file": 3}}, "geometry.file", match="string")
    raises_field({"geometry": {**mesh, "file": "a\x00b.mesh"}}, "geometry.file")
    s = scene_from_dict({"geometry": {**mesh, "file": "one_hex.mesh"}}, base_dir=DATA)
    assert s.geometry.file == str(MESH.resolve())
    s2 = scene_from_dict({"geometry": {**mesh, "file": str(MESH)}})
    assert s2 == s


def test_loading_rules():
    hs = {"scene": {"kind": "halfspace"}}
    raises_field({**hs, "loading": {"traction_ratios": []}}, "loading.traction_ratios")
    raises_field({**hs, "loading": {"traction_ratios": [0.2, 0.1]}},
                 "loading.traction_ratios", match="increasing")
    raises_field({**hs, "loading": {"traction_ratios": [0.1, 0.0]}},
                 "loading.traction_ratios[1]")
    raises_field({**hs, "loading": {"traction_load": "follow"}}, "loading.traction_load",
                 match="did you mean 'follower'")
    blk = {"scene": {"kind": "block"}}
    raises_field({**blk, "loading": {"top_displacement": [0, 0]}}, "loading.top_displacement")
    raises_field({**blk, "geometry": {"symmetry": "half_y"},
                  "loading": {"top_displacement": [0, 1e-4, 0]}}, "loading.top_displacement",
                 match="half_y")
    s = scene_from_dict({**blk, "loading": {"top_displacement": [0, 1e-4, 0]}})
    assert s.loading.top_displacement == (0.0, 1e-4, 0.0)


def test_snapshots():
    s = scene_from_dict({"output": {"snapshots_d": [1e-3, 0, 1e-3]}})
    assert s.output.snapshots_d == (0.0, 1e-3)
    raises_field({"output": {"snapshots_d": [3e-3]}}, "output.snapshots_d",
                 match="shear_distance")


def test_solver_tolerances():
    raises_field({"solver": {"newton_rtol": 0.0, "newton_atol": 0.0}}, "solver.newton_atol")
    scene_from_dict({"solver": {"newton_rtol": 0.0}})


# --------------------------------------------------------------------------- files


def test_load_scene_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_scene(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[scene\nname = 1\n")
    with pytest.raises(InputError, match="invalid TOML"):
        load_scene(bad)
    bad.write_bytes(b"\xff\xfe[scene]")
    with pytest.raises(InputError, match="UTF-8"):
        load_scene(bad)
    with pytest.raises(InputError, match="directory"):
        load_scene(tmp_path)


def test_name_defaults_to_stem(tmp_path):
    p = tmp_path / "my scene#1.toml"
    p.write_text('[material]\nmodel = "linear"\n')
    assert load_scene(p).name == "my_scene_1"
    assert scene_from_dict({}).name == "scene"


def test_load_scene_with_overrides():
    s = load_scene(SPHERE, overrides={"loading.normal_load": 2.12})
    assert s.loading.normal_load == 2.12 and s.name == "sphere_shear_P0.27_neohookean"


# --------------------------------------------------------------------------- round trips


def test_round_trip_examples():
    for path in (SPHERE, BLOCK):
        s = load_scene(path)
        assert scene_from_dict(s.to_dict()) == s
        assert scene_from_dict(tomllib.loads(scene_to_toml(s))) == s
        assert scene_from_dict(tomllib.loads(scene_to_toml(s, comments=True))) == s
        assert scene_from_dict(s.to_dict()).to_dict() == s.to_dict()
    for kind in KINDS:
        s = default_scene(kind)
        assert scene_from_dict(tomllib.loads(s.to_toml())) == s


def test_toml_writer_strings_and_values():
    d = {"top": 1, "t": {"s": 'a "q" \\ \n\t\x01\x7f é', "f": 1e-05, "i": -3, "b": False,
                         "l": [1.5, 2], "e": [], "big": 1e300, "neg": -0.0,
                         "odd key": "x"}}
    back = tomllib.loads(dict_to_toml(d))
    assert back == d
    assert math.copysign(1, back["t"]["neg"]) == -1


def test_to_dict_is_plain():
    d = default_scene("halfspace").to_dict()
    assert set(d) == set(SECTION_NAMES)
    assert isinstance(d["loading"]["traction_ratios"], list)
    assert d["material"] == {"model": "neo-hookean", "E": 1.8e6, "nu": 0.49,
                             "mu2_fraction": 0.5}


# --------------------------------------------------------------------------- overrides


def test_with_overrides():
    s = load_scene(SPHERE)
    s2 = s.with_overrides({"material.nu": 0.499})
    assert s2.material.nu == 0.499 and s2.material.E == 1.8e6 and s.material.nu == 0.49
    assert s2 == s.replace(material__nu=0.499)
    assert s2 != s and s2.name == s.name
    with pytest.raises(InputError, match="material.nu"):
        s.with_overrides({"material.nu": 0.5})
    with pytest.raises(InputError, match="exactly two"):
        s.with_overrides({"material.mu": 6e5})
    s3 = s.with_overrides({"material.E": None, "material.mu": 6e5})
    assert s3.material.given == ("nu", "mu") and s3.material.mu == 6e5
    with pytest.raises(InputError, match="did you mean 'normal_load'"):
        s.with_overrides({"loading.normal_lod": 1.0})
    with pytest.raises(InputError, match="section.key"):
        s.with_overrides({"nu": 0.3})
    # the explicit fbar of the file is kept: order 2 is then inconsistent
    with pytest.raises(InputError, match="discretisation.locking"):
        s.with_overrides({"discretisation.order": 2})
    s4 = s.with_overrides({"discretisation.order": 2, "discretisation.locking": None})
    assert s4.discretisation.locking == "none"
    # a default locking follows the new order
    d = default_scene().with_overrides({"discretisation.order": 2})
    assert d.discretisation.locking == "none"
    # switching off contact needs switching off friction too (one clear error)
    with pytest.raises(InputError, match="effects.friction"):
        s.with_overrides({"scene.kind": "block", "geometry.type": "box",
                          "effects.contact": False})
    # a default contact scene turned into a block takes the block defaults
    b = default_scene().with_overrides({"scene.kind": "block"})
    assert b.geometry.type == "box" and not b.needs_contact
    # mesh file overrides are relative to the scene file
    m = load_scene(BLOCK).with_overrides({"geometry.file": "one_hex.mesh"})
    assert m.geometry.file == str(MESH.resolve())


def test_get():
    s = load_scene(BLOCK)
    assert s.get("material.nu") == s.material.nu and s.get("material.mu2") == s.material.mu2
    assert s.get("loading.load_steps") == 4
    with pytest.raises(InputError, match="unknown"):
        s.get("loading.nope")


def test_parse_override():
    assert parse_override("material.nu=0.499") == ("material.nu", 0.499)
    assert parse_override(" effects.contact = false ") == ("effects.contact", False)
    assert parse_override("effects.friction=none") == ("effects.friction", "none")
    assert parse_override('scene.name="x y"') == ("scene.name", "x y")
    assert parse_override("output.snapshots_d=[0, 1e-3]") == ("output.snapshots_d", [0, 1e-3])
    assert parse_override("discretisation.order=2") == ("discretisation.order", 2)
    assert parse_override("material.E=") == ("material.E", None)
    with pytest.raises(InputError, match="section.key=value"):
        parse_override("material.nu")
    with pytest.raises(InputError, match="loading.normal_load"):
        parse_override("loading.normal_load=abc")
    with pytest.raises(InputError, match="did you mean 'material'"):
        parse_override("materail.nu=0.3")


# --------------------------------------------------------------------------- docs


def test_readme_lists_every_field():
    text = (ROOT / "scenes" / "README.md").read_text()
    for sec, cls in SECTIONS.items():
        assert f"[{sec}]" in text, sec
        for f in dataclasses.fields(cls):
            if f.name == "constants":
                assert "constants" in text
                continue
            assert f"`{f.name}`" in text, f"{sec}.{f.name} missing from scenes/README.md"
        for ks in section_keys(sec):
            assert f"`{ks.name}`" in text


def test_readme_field_tables_in_sync():
    text = (ROOT / "scenes" / "README.md").read_text()
    m = re.search(r"<!-- BEGIN FIELDS[^\n]*-->\n\n(.*)<!-- END FIELDS -->", text, re.S)
    assert m, "markers missing in scenes/README.md"
    assert m.group(1) == schema_markdown(), (
        "scenes/README.md is out of date: regenerate the block with `mfemcontact schema`")


def test_format_options_lists_everything():
    s = load_scene(SPHERE)
    text = format_options(s)
    for sec in SECTION_NAMES:
        for ks in section_keys(sec):
            assert f"{ks.key} " in text, ks.key
    assert "material.mu " in text and "(derived)" in text and "unused)" in text


# --------------------------------------------------------------------------- hypothesis

finite = dict(allow_nan=False, allow_infinity=False)
NAMES = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,30}", fullmatch=True)


def pos(lo, hi):
    return st.floats(lo, hi, **finite)


@st.composite
def valid_scene_dicts(draw):
    """Random valid scene dicts, each key present or not."""
    kind = draw(st.sampled_from(KINDS))
    maybe = st.booleans()

    def put(sec, key, value):
        if draw(maybe):
            d.setdefault(sec, {})[key] = value

    d: dict = {"scene": {"kind": kind}}
    put("scene", "name", draw(NAMES))
    put("scene", "description", draw(st.text(max_size=20)))
    gtype = draw(st.sampled_from(GEOMETRY_FOR_KIND[kind]))
    d["geometry"] = {"type": gtype}
    R = draw(pos(1e-3, 2e-2))
    h = R * draw(pos(0.01, 1.0))
    d["geometry"].update(cap_radius=R, cap_height=h,
                         cylinder_radius=math.sqrt(2 * R * h - h * h) * draw(pos(1.0001, 3)))
    put("geometry", "cylinder_height", draw(pos(1e-4, 1.0)))
    put("geometry", "load_radius", draw(pos(1e-5, 1.0)))
    put("geometry", "radius_factor", draw(pos(1.01, 50)))
    for k in ("lx", "ly", "lz"):
        put("geometry", k, draw(pos(1e-5, 1.0)))
    if gtype == "mesh_file":
        d["geometry"]["file"] = str(MESH)
    if gtype == "gmsh":
        d["geometry"]["file"] = str(ROOT / "meshes" / "pdms_cap.geo")
        put("geometry", "parameters", {"lc": draw(pos(1e-3, 1e-2))})
    sym = draw(st.sampled_from(["none", "half_y"]))
    put("geometry", "symmetry", sym)
    model = draw(st.sampled_from(["neo-hookean", "mooney-rivlin", "linear"]))
    mu, nu = draw(pos(1e3, 1e9)), draw(pos(-0.9, 0.499))
    full = dict(mu=mu, nu=nu, E=2 * mu * (1 + nu), kappa=2 * mu * (1 + nu) / (3 * (1 - 2 * nu)))
    pair = draw(st.sampled_from([(a, b) for i, a in enumerate(ELASTIC_CONSTANTS)
                                 for b in ELASTIC_CONSTANTS[i + 1:]]))
    d["material"] = {"model": model, **{k: full[k] for k in pair}}
    put("material", "mu2_fraction", draw(pos(0, 0.99)))
    put("effects", "finite_strain", model != "linear")
    if kind == "contact":
        put("effects", "contact", True)
        put("effects", "friction", draw(st.sampled_from(
            ["none", "tresca", "coulomb-orowan", "coulomb"])))
        put("loading", "approach", draw(st.sampled_from(["frictionless", "stick"])))
    else:
        put("effects", "contact", False)
        put("effects", "friction", "none")
    put("effects", "shear_strength", draw(pos(1.0, 1e9)))
    put("effects", "friction_coefficient", draw(st.one_of(pos(1e-3, 100), st.integers(1, 50))))
    put("effects", "regularisation", draw(st.booleans()))
    put("effects", "regularisation_time", draw(pos(1e-3, 10)))
    put("loading", "normal_load", draw(pos(1e-3, 10)))
    put("loading", "normal_steps", draw(st.integers(1, 100)))
    dist = draw(pos(0, 1e-2))
    d.setdefault("loading", {})["shear_distance"] = dist
    put("loading", "shear_velocity", draw(pos(1e-6, 1e-2)))
    dts = sorted(draw(st.lists(pos(1e-6, 10), min_size=3, max_size=3)))
    for k, v in zip(("dt_min", "dt_initial", "dt_max"), dts):
        d["loading"][k] = v
    put("loading", "traction_ratios",
        sorted(set(draw(st.lists(pos(1e-3, 1.0), min_size=1, max_size=5)))))
    put("loading", "traction_load", draw(st.sampled_from(["follower", "dead"])))
    uy = 0.0 if (sym == "half_y" or draw(maybe)) else draw(pos(-1e-3, 1e-3))
    put("loading", "top_displacement", [draw(pos(-1e-3, 1e-3)), uy, draw(pos(-1e-3, 1e-3))])
    put("loading", "load_steps", draw(st.integers(1, 20)))
    order = draw(st.integers(1, 3))
    d["discretisation"] = {"order": order}
    if order == 1:
        put("discretisation", "locking", draw(st.sampled_from(["none", "fbar"])))
    hsz = draw(pos(1e-5, 1e-2))
    d["discretisation"]["element_size"] = hsz
    put("discretisation", "rim_element_size", hsz * draw(pos(0, 1)))
    put("discretisation", "rim_refine_factor", draw(pos(1.01, 5)))
    put("discretisation", "refine_uniform", draw(st.integers(0, 3)))
    if draw(st.booleans()):  # rim following needs the rim refinement it adapts
        d["discretisation"].update(rim_following=True, rim_element_size=hsz * draw(pos(0.01, 1)),
                                   rim_nc_levels=draw(st.integers(1, 4)),
                                   rim_depth_layers=draw(st.integers(1, 8)))
    put("solver", "linear_solver", draw(st.sampled_from(["direct", "krylov"])))
    put("solver", "newton_max_iterations", draw(st.integers(1, 100)))
    put("solver", "newton_rtol", draw(pos(1e-14, 0.5)))
    put("solver", "newton_atol", draw(pos(0, 1)))
    put("solver", "line_search", draw(st.booleans()))
    put("solver", "rho_normal", draw(pos(0, 1e12)))
    put("solver", "step_growth", draw(pos(1, 4)))
    put("solver", "step_cut", draw(pos(0.01, 0.99)))
    put("solver", "max_cutbacks", draw(st.integers(0, 30)))
    put("output", "every", draw(st.integers(1, 10)))
    put("output", "vtu", draw(st.booleans()))
    put("output", "snapshots_d", draw(st.lists(pos(0, dist), max_size=4)) if kind == "contact"
        else [])
    return d


@FUZZ
@given(valid_scene_dicts())
def test_valid_scenes_round_trip(d):
    s = scene_from_dict(d)
    assert isinstance(s, Scene)
    # explicitly given values are kept (numbers as floats, lists as tuples)
    for sec, body in d.items():
        for key, value in body.items():
            got = s.get(f"{sec}.{key}")
            if key == "snapshots_d":
                assert got == tuple(sorted(set(value)))
            elif key == "file":
                assert got == os.path.abspath(value)
            elif isinstance(value, list):
                assert got == tuple(value)
            else:
                assert got == value
    assert scene_from_dict(s.to_dict()) == s
    text = scene_to_toml(s)
    assert scene_from_dict(tomllib.loads(text)) == s
    assert scene_to_toml(scene_from_dict(tomllib.loads(text))) == text
    # derived constants agree with the given pair
    m = s.material
    assert m.E == pytest.approx(2 * m.mu * (1 + m.nu), rel=1e-9)
    assert m.kappa == pytest.approx(m.E / (3 * (1 - 2 * m.nu)), rel=1e-6)
    # composable effects
    assert s.needs_friction <= s.needs_contact and s.needs_regularisation <= s.needs_friction


BASE = load_scene(SPHERE).to_dict()
ALL_KEYS = [(sec, ks) for sec in SECTION_NAMES for ks in section_keys(sec)]
WRONG_TYPES = {
    "float": st.one_of(st.text(max_size=5), st.booleans(), st.lists(st.floats(), max_size=2),
                       st.dictionaries(st.text(max_size=2), st.integers(), max_size=1)),
    "int": st.one_of(st.floats(), st.text(max_size=5), st.booleans(), st.just([1])),
    "bool": st.one_of(st.integers(), st.floats(), st.text(max_size=5), st.just([True])),
    "str": st.one_of(st.integers(), st.floats(), st.booleans(), st.just(["a"])),
    "floats": st.one_of(st.text(max_size=5), st.floats(), st.booleans(),
                        st.lists(st.one_of(st.text(max_size=3), st.booleans()), min_size=1,
                                 max_size=3)),
    "vec3": st.one_of(st.text(max_size=5), st.floats(),
                      st.lists(st.floats(**finite), max_size=2),
                      st.lists(st.floats(**finite), min_size=4, max_size=5)),
    "strs": st.one_of(st.text(max_size=5), st.floats(), st.just([1]), st.just([""]),
                      st.just(["a", "a"])),
    "table": st.one_of(st.text(max_size=5), st.floats(), st.just([1.0]),
                       st.just({"lc": "x"}), st.just({"lc": True})),
}


def out_of_range(ks):
    """Strategy of values of the right type outside the allowed range/choices."""
    if ks.choices is not None:
        return st.text(max_size=12).filter(lambda v: v not in ks.choices)
    iv = ks.interval
    if ks.type == "str":  # scene.name / file / description: only name is constrained
        return st.just("bad name!")
    if iv is None:
        return st.nothing()
    options = []
    if ks.type == "int":
        if math.isfinite(iv.lo):
            options.append(st.integers(max_value=int(iv.lo) - (0 if not iv.lo_closed else 1)))
        if math.isfinite(iv.hi):
            options.append(st.integers(min_value=int(iv.hi) + (0 if not iv.hi_closed else 1)))
        return st.one_of(options) if options else st.nothing()
    return _bad_floats(ks, iv)


def _bad_floats(ks, iv):
    bad = [st.just(math.nan)]
    if math.isfinite(iv.lo):
        bad.append(st.floats(max_value=iv.lo, exclude_max=iv.lo_closed, **finite))
    else:
        bad.append(st.just(-math.inf))
    if math.isfinite(iv.hi):
        bad.append(st.floats(min_value=iv.hi, exclude_min=iv.hi_closed, **finite))
    else:
        bad.append(st.just(math.inf))
    bad = st.one_of(bad).filter(lambda x: not x in iv)
    if ks.type in ("floats", "vec3"):
        return bad.map(lambda x: [0.0, x, 0.0] if ks.type == "vec3" else [x])
    return bad


INCONSISTENT = [
    ({"effects": {"contact": False}}, "effects."),
    ({"scene": {"kind": "block"}}, "geometry.type"),
    ({"scene": {"kind": "halfspace"}}, "geometry.type"),
    ({"material": {"model": "linear"}}, "effects.finite_strain"),
    ({"loading": {"dt_min": 0.3}}, "loading.dt_min"),
    ({"loading": {"dt_max": 0.1}}, "loading.dt_initial"),
    ({"discretisation": {"order": 2}}, "discretisation.locking"),
    ({"discretisation": {"rim_element_size": 2e-3}}, "discretisation.rim_element_size"),
    ({"material": {"mu": 6e5}}, "material.mu"),
    ({"geometry": {"type": "mesh_file", "file": "missing.mesh"}}, "geometry.file"),
    ({"geometry": {"cap_height": 10e-3}}, "geometry.cap_height"),
    ({"output": {"snapshots_d": [5e-3]}}, "output.snapshots_d"),
    ({"solver": {"newton_rtol": 0.0, "newton_atol": 0.0}}, "solver.newton_atol"),
    ({"bogus": {}}, "bogus"),
]


@st.composite
def bad_scene(draw):
    """(dict, field): a valid base with one mutation that must be rejected."""
    d = copy.deepcopy(BASE)
    how = draw(st.sampled_from(["type", "range", "unknown_key", "inconsistent"]))
    if how == "type":
        sec, ks = draw(st.sampled_from(ALL_KEYS))
        d[sec][ks.name] = draw(WRONG_TYPES[ks.type])
        if sec == "material" and ks.name in ELASTIC_CONSTANTS:
            for other in ELASTIC_CONSTANTS:  # keep exactly two constants
                if other != ks.name and other in d[sec] and len(
                        [c for c in ELASTIC_CONSTANTS if c in d[sec]]) > 2:
                    del d[sec][other]
        return d, ks.key
    if how == "range":
        sec, ks = draw(st.sampled_from([(s, k) for s, k in ALL_KEYS
                                        if k.choices or k.interval or k.name == "name"]))
        value = draw(out_of_range(ks))
        d[sec][ks.name] = value
        if sec == "material" and ks.name in ("mu", "kappa"):
            d[sec].pop("E")
        return d, ks.key
    if how == "unknown_key":
        sec = draw(st.sampled_from(SECTION_NAMES))
        key = draw(st.text(min_size=1, max_size=12).filter(
            lambda k: k not in {ks.name for ks in section_keys(sec)}))
        d[sec][key] = draw(st.one_of(st.integers(), st.text(max_size=3)))
        return d, f"{sec}.{key}"
    change, field = draw(st.sampled_from(INCONSISTENT))
    for sec, body in change.items():
        d.setdefault(sec, {}).update(body)
    return d, field


@FUZZ
@given(bad_scene())
def test_bad_scenes_raise_one_input_error_naming_the_field(case):
    d, field = case
    with pytest.raises(InputError) as info:
        scene_from_dict(d, base_dir=DATA)
    assert field in str(info.value), (field, str(info.value))
    assert str(info.value).startswith(info.value.field)


ANY_VALUE = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=8)


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(ALL_KEYS), ANY_VALUE), min_size=1, max_size=4),
       st.dictionaries(st.text(max_size=6), ANY_VALUE, max_size=2))
def test_garbage_gives_only_input_errors(changes, extra_sections):
    d = copy.deepcopy(BASE)
    for (sec, ks), value in changes:
        d[sec][ks.name] = value
    d.update(extra_sections)
    try:
        s = scene_from_dict(d, base_dir=DATA)
    except InputError as exc:
        assert isinstance(exc.field, str) and exc.field and str(exc).startswith(exc.field)
    else:
        assert scene_from_dict(s.to_dict()) == s


@FUZZ
@given(st.sampled_from(ALL_KEYS), st.text(max_size=15))
def test_garbage_command_line_overrides(item, raw):
    sec, ks = item
    s = default_scene()
    try:
        key, value = parse_override(f"{ks.key}={raw}")
        s2 = s.with_overrides({key: value})
    except InputError as exc:
        assert ks.key in str(exc) or exc.field in ("--set",)
    else:
        assert scene_from_dict(tomllib.loads(scene_to_toml(s2))) == s2

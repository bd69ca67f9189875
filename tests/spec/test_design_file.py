"""Design files: round trip, plain system files, validation with key paths."""

import tomllib

import numpy as np
import pytest

from toolkit.errors import ConfigError
from toolkit.spec.design_file import SCHEMA, load_design, parse_design, save_design
from toolkit.spec.system_file import default_system_path, load_system

#: exact float round trip through TOML text (repr of doubles)
ROUNDTRIP_TOL = 0.0


@pytest.fixture(scope="module")
def default_design():
    return load_design(default_system_path())


def _doc(design):
    return design.to_dict()


def test_plain_system_file_gives_its_own_values(default_design):
    s = load_system()
    d = default_design
    assert d.gain == s.gain
    assert d.weights == s.combinations
    np.testing.assert_array_equal(d.damping["wrist"], s.law.damping["wrist"])
    np.testing.assert_array_equal(d.dead_zone["wrist"], s.law.dead_zone["wrist"])
    assert d.rates == s.rates
    assert d.verdicts == {}
    assert d.adaptive is None
    assert d.provenance["system_sha256"] == s.source_sha256
    # stiffness range from the box: 2e5·(1 − 0.5) … 2e5·(1 + 1)
    assert d.assumptions["stiffness_N_per_m"] == [1.0e5, 4.0e5]


def test_roundtrip_is_exact(default_design, tmp_path):
    d = default_design.replace(gain=3.25, adaptive={"lambda_0": 6.0, "lambda_inf": 3.0, "slope_0": 30.0},
                               damping={"wrist": np.array([2400.0, 2400.0, 2500.0, 9.0, 9.0, 9.0])})
    d = d.replace(verdicts={"gain": {"condition": "λ ≤ λ_max", "holds": True, "value": 3.25, "bound": 7.0, "margin": 3.75}})
    p = save_design(d, tmp_path / "d.toml")
    d2 = load_design(p)
    assert tomllib.loads(p.read_text())["schema"] == SCHEMA
    assert d2.gain == 3.25
    assert d2.adaptive == d.adaptive
    np.testing.assert_array_equal(d2.damping["wrist"], d.damping["wrist"])
    assert d2.verdicts == d.verdicts
    assert d2.system.raw == d.system.raw
    # the embedded system carries the design's values: M_f = Ŵ⁻¹ B⁻¹ K W (eq. 26)
    th = d2.system.box.sample(8, seed=3)
    a, b = d.system.evaluate(th), d2.system.evaluate(th)
    for k in a:
        assert np.max(np.abs(a[k] - b[k])) <= ROUNDTRIP_TOL
    m_old = default_design.system.evaluate(th)["wrist"]
    np.testing.assert_allclose(b["wrist"][:, 2, 2], m_old[:, 2, 2] * 500.0 / 2500.0, rtol=1e-12)
    assert d2.system.gain == 3.25


def test_save_is_atomic_and_leaves_no_temp(default_design, tmp_path):
    save_design(default_design, tmp_path / "d.toml")
    assert [q.name for q in tmp_path.iterdir()] == ["d.toml"]


@pytest.mark.parametrize("edit, key", [
    (lambda d: d.__setitem__("bogus", 1), "bogus"),
    (lambda d: d["control"].__setitem__("gian", 1.0), "control.gian"),
    (lambda d: d["control"].__setitem__("gain", -1.0), "control.gain"),
    (lambda d: d["combinations"]["cover"].__setitem__("left", 0.7), "combinations.cover"),
    (lambda d: d["combinations"]["cover"].__setitem__("middle", 0.0), "combinations.cover.middle"),
    (lambda d: d["force_sensors"]["wrist"].__setitem__("damping", [1.0, 2.0]), "force_sensors.wrist.damping"),
    (lambda d: d["force_sensors"]["wrist"].__setitem__("damping", [0.0] * 6), "force_sensors.wrist.damping"),
    (lambda d: d["force_sensors"]["wrist"].__setitem__("dead_zone", [-1.0] * 6), "force_sensors.wrist.dead_zone"),
    (lambda d: d["rates"].__setitem__("inter_camera_delay_ms", 90.0), "rates.inter_camera_delay_ms"),
    (lambda d: d["system"]["control"].__setitem__("gain", "fast"), "system.control.gain"),
    (lambda d: d["system"]["cameras"]["left"].__setitem__("colour", 1), "system.cameras.left.colour"),
    (lambda d: d.__setitem__("assumptions", {"friction": [0.5, 0.1]}), "assumptions.friction"),
    (lambda d: d.__setitem__("verdicts", {"gain": {"holds": True}}), "verdicts.gain.condition"),
    (lambda d: d.__setitem__("verdicts", {"gain": {"condition": "λ < λ_max", "holds": True, "sense": "<="}}),
     "verdicts.gain.sense"),
    (lambda d: d.__setitem__("schema", "taskfn.design/99"), "schema"),
    (lambda d: d["assumptions"]["error_box"].__setitem__("left.depth_scale", [-1.5, 0.5]),
     'assumptions.error_box."left.depth_scale"'),
])
def test_invalid_design_names_the_key(default_design, edit, key):
    doc = _doc(default_design)
    edit(doc)
    with pytest.raises(ConfigError) as ei:
        parse_design(doc, "x.toml")
    assert ei.value.key == key
    assert "x.toml" in str(ei.value)


def test_not_toml_is_a_config_error(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("schema = \n")
    with pytest.raises(ConfigError):
        load_design(p)


def test_a_scale_error_box_bound_at_or_below_minus_1_is_refused(default_design):
    """As in a system file: ``s ≤ −1`` makes the true focal length, depth or stiffness ``(1 + s)·nominal ≤ 0``."""
    doc = _doc(default_design)
    doc["assumptions"]["error_box"]["wrist.stiffness_scale"] = [-2.0, 1.0]
    with pytest.raises(ConfigError) as ei:
        parse_design(doc, "x.toml")
    assert str(ei.value) == ('x.toml: assumptions.error_box."wrist.stiffness_scale": lower bound -2 must be > -1 '
                             '(a scale error s multiplies by 1 + s), got [-2.0, 1.0]')


def test_a_design_with_the_system_schema_says_the_schema_is_wrong(default_design, tmp_path):
    """Not "assumptions: unknown key" (the design's tables refused one by one as a system file's)."""
    import tomli_w

    doc = _doc(default_design)
    doc["schema"] = "taskfn.system/1"
    p = tmp_path / "d.toml"
    p.write_text(tomli_w.dumps(doc))
    want = (f"{p}: schema: 'taskfn.system/1' is a system file's schema, but this is a design file (it has "
            f"[system], [assumptions], [provenance]); a design file has schema = {SCHEMA!r}")
    for load in (load_design, load_system):
        with pytest.raises(ConfigError) as ei:
            load(p)
        assert str(ei.value) == want and ei.value.key == "schema"


def test_a_system_file_with_the_design_schema_says_the_schema_is_wrong(tmp_path):
    text = default_system_path().read_text(encoding="utf-8").replace('schema = "taskfn.system/1"',
                                                                       f'schema = "{SCHEMA}"', 1)
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load_design(p)
    assert str(ei.value) == (f"{p}: schema: {SCHEMA!r} is a design file's schema, but this is a system file (it has "
                             "[cameras] and no [system]); a system file has schema = 'taskfn.system/1'")
    with pytest.raises(ConfigError, match=r"must be 'taskfn\.system/1', got 'taskfn\.design/1'$"):
        load_system(p)


def test_a_design_given_to_a_system_command_names_the_schema(default_design, tmp_path):
    p = save_design(default_design, tmp_path / "d.toml")
    with pytest.raises(ConfigError) as ei:
        load_system(p)
    assert ei.value.key == "schema" and "(a design file: taskfn check, contact, document and simulate" in str(ei.value)

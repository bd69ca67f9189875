"""Every bad system file gives its error: file, key path and expectation.

Each case mutates the shipped default (``toolkit/data/default_system.toml``,
loaded with tomllib) into a small broken variant and feeds it to
:func:`toolkit.spec.system_file.parse_system`; the :class:`ConfigError` must name the
key path and say what was expected. The same files on disk through the CLI
(``taskfn report bad.toml``) exit with code 2 and print one line, no
traceback.
"""

from __future__ import annotations

import copy
import math
import tomllib

import pytest

from toolkit import cli
from toolkit.errors import ConfigError, InputError, TaskfnError
from toolkit.spec.system_file import default_system_path, load_system, parse_system


@pytest.fixture(scope="module")
def default_doc():
    return tomllib.loads(default_system_path().read_text(encoding="utf-8"))


def _set(path, value):
    """Mutator setting ``doc[path…] = value`` (path: list of keys/indices)."""

    def f(doc):
        d = doc
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value

    return f


def _del(path):
    def f(doc):
        d = doc
        for k in path[:-1]:
            d = d[k]
        del d[path[-1]]

    return f


def _both(*fs):
    def f(doc):
        for g in fs:
            g(doc)

    return f


COLLINEAR = [[x, 0.0, 0.0] for x in (-50.0, -25.0, 0.0, 25.0, 50.0, 75.0)]

#: (case id, mutation, expected key path, expected text in the message)
CASES = [
    # the three messages of the issue
    ("point-behind-camera", _set(["cameras", "left", "target", "points_mm", 3], [-50.0, 30.0, -600.0]),
     "cameras.left.target.points_mm[3]", "depth must be > 0 (point behind the camera)"),
    ("weights-sum-0.7", _set(["combinations", "cover", "right"], 0.2),
     "combinations.cover", "κ must be ≥ 0 and sum to 1, got 0.7"),
    ("collinear-target", _set(["cameras", "left", "target", "points_mm"], COLLINEAR),
     "cameras.left", "L* has rank 5 < 6"),
    # weights
    ("negative-weight", _both(_set(["combinations", "cover", "left"], 1.5), _set(["combinations", "cover", "right"], -0.5)),
     "combinations.cover", "κ must be ≥ 0"),
    ("unknown-sensor-in-combination", _set(["combinations", "insertion", "middle"], 0.0),
     "combinations.insertion.middle", "unknown sensor (expected one of: left, right, wrist)"),
    ("weight-not-a-number", _set(["combinations", "cover", "left"], "half"),
     "combinations.cover.left", "must be a finite number, got 'half'"),
    ("combination-not-a-table", _set(["combinations", "cover"], 0.5),
     "combinations.cover", "must be a non-empty table sensor = κ"),
    # unknown keys
    ("unknown-top-level-key", _set(["gain"], 0.1), "gain", "unknown key (expected one of:"),
    ("unknown-camera-key", _set(["cameras", "left", "focal"], 3.0), "cameras.left.focal", "unknown key"),
    ("unknown-contact-key", _set(["force_sensors", "wrist", "contact", "damping"], 1.0),
     "force_sensors.wrist.contact.damping", "unknown key"),
    # wrong types
    ("gain-is-a-string", _set(["control", "gain"], "fast"), "control.gain", "must be a finite number, got 'fast'"),
    ("focal-is-a-bool", _set(["cameras", "left", "intrinsics", "fx"], True), "cameras.left.intrinsics.fx", "must be a finite number"),
    ("point-has-two-coordinates", _set(["cameras", "left", "target", "points_mm", 3], [-50.0, 30.0]),
     "cameras.left.target.points_mm[3]", "must be a list of 3 numbers"),
    ("pose-xyz-too-short", _set(["cameras", "right", "pose", "xyz_mm"], [250.0, 0.0]),
     "cameras.right.pose.xyz_mm", "must be a list of 3 numbers"),
    ("camera-not-a-table", _set(["cameras", "left"], 5), "cameras.left", "must be a table"),
    ("errors-is-a-list", _set(["cameras", "left", "errors"], [1, 2]), "cameras.left.errors", "must be a table, got list"),
    ("error-range-not-numbers", _set(["cameras", "left", "errors", "u0_px"], [-1.0, "2"]),
     "cameras.left.errors.u0_px", "must be a list of 2 numbers"),
    ("name-not-a-string", _set(["name"], 5), "name", "must be a string"),
    ("depth-not-a-choice", _set(["cameras", "left", "depth"], "average"), "cameras.left.depth", 'must be "per-point" or { constant_mm = <depth> }'),
    ("gain-infinite", _set(["control", "gain"], math.inf), "control.gain", "must be a finite number"),
    # missing required keys
    ("missing-control", _del(["control"]), "control", "required key is missing"),
    ("missing-fx", _del(["cameras", "left", "intrinsics", "fx"]), "cameras.left.intrinsics.fx", "required key is missing"),
    ("missing-target", _del(["cameras", "right", "target"]), "cameras.right.target", "required key is missing"),
    ("missing-stiffness", _del(["force_sensors", "wrist", "contact", "stiffness_N_per_m"]),
     "force_sensors.wrist.contact.stiffness_N_per_m", "required key is missing"),
    ("missing-damping", _del(["force_sensors", "wrist", "damping"]), "force_sensors.wrist.damping", "required key is missing"),
    # ranges and values
    ("error-range-lo-above-hi", _set(["cameras", "left", "errors", "u0_px"], [20.0, -20.0]),
     "cameras.left.errors.u0_px", "range must be [lo, hi] with lo ≤ hi, got [20.0, -20.0]"),
    # a scale error s makes the true value (1 + s) × the nominal: s ≤ −1 is no focal length, depth or stiffness
    ("depth-scale-below-minus-1", _set(["cameras", "left", "errors", "depth_scale"], [-1.5, 0.50]),
     "cameras.left.errors.depth_scale",
     "lower bound -1.5 must be > -1 (a scale error s multiplies by 1 + s), got [-1.5, 0.5]"),
    ("focal-scale-at-minus-1", _set(["cameras", "right", "errors", "fy_scale"], [-1.0, 0.1]),
     "cameras.right.errors.fy_scale", "lower bound -1 must be > -1 (a scale error s multiplies by 1 + s)"),
    ("stiffness-scale-below-minus-1", _set(["force_sensors", "wrist", "errors", "stiffness_scale"], [-2, 1.0]),
     "force_sensors.wrist.errors.stiffness_scale", "lower bound -2 must be > -1 (a scale error s multiplies by 1 + s)"),
    ("scale-range-below-minus-1", _set(["cameras", "left", "errors", "fx_scale"], [-3.0, -2.0]),
     "cameras.left.errors.fx_scale", "lower bound -3 must be > -1"),
    ("negative-gain", _set(["control", "gain"], -0.1), "control.gain", "must be > 0, got -0.1"),
    ("teach-images-fraction", _set(["cameras", "left", "teach_images"], 2.5), "cameras.left.teach_images",
     "must be an integer ≥ 1 (images averaged to teach s*), got 2.5"),
    ("teach-images-zero", _set(["cameras", "left", "teach_images"], 0), "cameras.left.teach_images",
     "must be an integer ≥ 1 (images averaged to teach s*), got 0"),
    ("zero-damping", _set(["force_sensors", "wrist", "damping", "force_Ns_per_m"], 0.0),
     "force_sensors.wrist.damping.force_Ns_per_m", "must be > 0"),
    ("zero-normal", _set(["force_sensors", "wrist", "contact", "normal"], [0.0, 0.0, 0.0]),
     "force_sensors.wrist.contact.normal", "must be a non-zero vector"),
    ("point-outside-image", _set(["cameras", "left", "target", "points_mm", 3], [-500.0, 30.0, 0.0]),
     "cameras.left.target.points_mm[3]", "projects outside the 768×576 image"),
    ("delay-exceeds-period", _set(["rates", "inter_camera_delay_ms"], 90.0),
     "rates.inter_camera_delay_ms", "must be < vision_period_ms (80), got 90"),
    ("wrong-schema", _set(["schema"], "taskfn.system/2"), "schema", "must be 'taskfn.system/1'"),
    ("unknown-contact-model", _set(["force_sensors", "wrist", "contact", "model"], "sticky"),
     "force_sensors.wrist.contact.model", "must be 'point' or 'multi-point', got 'sticky'"),
    # unknown error parameter names
    ("unknown-camera-error-parameter", _set(["cameras", "left", "errors", "focal_scale"], [-0.1, 0.1]),
     "cameras.left.errors.focal_scale", "unknown error parameter (expected one of: fx_scale,"),
    ("camera-error-on-force-sensor", _set(["force_sensors", "wrist", "errors", "fx_scale"], [-0.1, 0.1]),
     "force_sensors.wrist.errors.fx_scale", "unknown error parameter (expected one of: normal_tilt_x_deg,"),
    # 2.5-D features
    ("unknown-features", _set(["cameras", "left", "features"], "2d"),
     "cameras.left.features", "must be one of 'points', '2.5d', got '2d'"),
    ("25d-non-coplanar-target", _both(_set(["cameras", "left", "features"], "2.5d"),
                                      _set(["cameras", "left", "target", "points_mm", 0], [-100.0, -75.0, 20.0])),
     "cameras.left.target.points_mm", "2.5-D features need coplanar points (out of plane by"),
    ("25d-three-points", _both(_set(["cameras", "left", "features"], "2.5d"),
                               _set(["cameras", "left", "target", "points_mm"], [[0.0, 0.0, 0.0], [50.0, 0.0, 0.0],
                                                                                  [0.0, 50.0, 0.0]])),
     "cameras.left.target.points_mm", "2.5-D features need at least 4 coplanar points, got 3"),
]


def test_default_system_is_valid(default_doc):
    s = parse_system(copy.deepcopy(default_doc), "default.toml")
    assert set(s.cameras) == {"left", "right"} and set(s.force_sensors) == {"wrist"}
    assert s.combinations == {"cover": {"left": 0.5, "right": 0.5}, "insertion": {"right": 0.5, "wrist": 0.5}}
    assert s.gain == 0.1 and s.box.dim == 25


@pytest.mark.parametrize("case,mutate,key,expected", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_its_error(case, mutate, key, expected, default_doc):
    doc = copy.deepcopy(default_doc)
    mutate(doc)
    with pytest.raises(ConfigError) as info:
        parse_system(doc, "x.toml")
    exc = info.value
    assert isinstance(exc, TaskfnError)
    assert exc.file == "x.toml"
    assert exc.key == key
    assert expected in exc.message
    assert str(exc).startswith(f"x.toml: {key}: ")
    assert "\n" not in str(exc)


def test_the_shipped_25d_example_loads_and_a_point_feature_matrix_is_refused_in_one_line():
    from toolkit.spec.system_file import example_25d_system_path

    s = load_system(example_25d_system_path())
    assert {c.features for c in s.cameras.values()} == {"2.5d"}
    with pytest.raises(InputError) as exc:
        s.cameras["left"].matrices()
    assert "\n" not in str(exc.value) and "(cameras.left.features = '2.5d')" in str(exc.value)


def test_the_25d_example_is_the_default_with_25d_cameras(default_doc):
    # one set-up, two feature kinds: the example may not drift from the default
    from toolkit.spec.system_file import example_25d_system_path

    ex = tomllib.loads(example_25d_system_path().read_text(encoding="utf-8"))
    for c in ("left", "right"):
        assert ex["cameras"][c].pop("features") == "2.5d"
    for k in ("name", "description"):
        ex.pop(k)
    base = copy.deepcopy(default_doc)
    for k in ("name", "description"):
        base.pop(k)
    assert ex == base


def test_negative_weight_names_the_offending_sensor(default_doc):
    """κ = (1.5, −0.5) sums to 1: the message must say which κ is negative, not "got 1"."""
    doc = copy.deepcopy(default_doc)
    doc["combinations"]["cover"].update(left=1.5, right=-0.5)
    with pytest.raises(ConfigError, match=r"right = -0\.5") as info:
        parse_system(doc, "x.toml")
    assert info.value.key == "combinations.cover"


def test_invalid_toml_and_missing_file(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("schema = \"taskfn.system/1\"\n[control\ngain = 0.1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid TOML") as info:
        load_system(bad)
    assert info.value.file == str(bad)
    with pytest.raises(FileNotFoundError):
        load_system(tmp_path / "absent.toml")


def _toml_dump(doc) -> str:
    import tomli_w

    return tomli_w.dumps(doc)


CLI_CASES = [c for c in CASES if c[0] in {
    "point-behind-camera", "weights-sum-0.7", "collinear-target", "unknown-camera-key", "gain-is-a-string",
    "missing-fx", "error-range-lo-above-hi", "unknown-camera-error-parameter", "unknown-sensor-in-combination",
    "depth-scale-below-minus-1", "stiffness-scale-below-minus-1"}]


@pytest.mark.parametrize("case,mutate,key,expected", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_report_on_bad_file_exits_2_with_one_line(case, mutate, key, expected, default_doc, tmp_path, capsys):
    doc = copy.deepcopy(default_doc)
    mutate(doc)
    path = tmp_path / "bad.toml"
    path.write_text(_toml_dump(doc), encoding="utf-8")
    code = cli.main(["report", str(path)])
    out, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert f"{path}: {key}: " in lines[0] and expected in lines[0]
    assert out == ""


def test_cli_report_missing_file_exits_2(tmp_path, capsys):
    code = cli.main(["report", str(tmp_path / "absent.toml")])
    _, err = capsys.readouterr()
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "absent.toml" in err and "Traceback" not in err


def test_cli_subprocess_bad_file_exits_2_without_traceback(default_doc, tmp_path):
    """The real console entry (``python -m toolkit``), as a user runs it."""
    import subprocess
    import sys

    doc = copy.deepcopy(default_doc)
    doc["combinations"]["cover"]["right"] = 0.2
    path = tmp_path / "bad.toml"
    path.write_text(_toml_dump(doc), encoding="utf-8")
    p = subprocess.run([sys.executable, "-m", "toolkit", "report", str(path)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [f"taskfn: error: {path}: combinations.cover: κ must be ≥ 0 and sum to 1, got 0.7"]
    assert "Traceback" not in p.stderr and p.stdout == ""


def test_teach_images_is_read_per_camera(default_doc):
    """The shipped default teaches from 16 images; a camera without the key teaches from one."""
    assert parse_system(default_doc).cameras["right"].teach_images == 16
    doc = copy.deepcopy(default_doc)
    doc["cameras"]["left"]["teach_images"] = 4
    del doc["cameras"]["right"]["teach_images"]
    s = parse_system(doc)
    assert s.cameras["left"].teach_images == 4 and s.cameras["right"].teach_images == 1

"""System files (TOML): loading and validation with key-path error messages.

The format is documented in ``docs/system-file.md``; the shipped default
(``toolkit/data/default_system.toml``) is the paper's set-up. Every error
raised here is a :class:`toolkit.errors.ConfigError` naming the file, the
key path and what was expected; unknown keys are rejected.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import ConfigError, InputError
from toolkit.io import read_input_bytes
from toolkit.models.camera import Intrinsics, normalized_to_pixel, project
from toolkit.models.contact import ContactModel, ContactPoint, PegInHole
from toolkit.models.geometry import pose
from toolkit.paper.calibration import ErrorBox, ErrorParam
from toolkit.paper.law import INTERACTION_CHOICES, ControlLaw, Rates, validate_weights
from toolkit.paper.positivity import numerical_rank
from toolkit.paper.subsystem import CAMERA_ERRORS, FORCE_ERRORS, CameraSubsystem, ForceSubsystem
from toolkit.paper.system import System

SCHEMA = "taskfn.system/1"
DEG = math.pi / 180.0
#: every bound of a relative error ``*_scale`` must exceed this: the true value is ``(1 + s)`` × the nominal
SCALE_ERROR_MIN = -1.0


def default_system_path() -> Path:
    """Path of the shipped default system (the paper's two-camera + force set-up)."""
    return Path(str(resources.files("toolkit") / "data" / "default_system.toml"))


def example_25d_system_path() -> Path:
    """Path of the shipped 2.5-D example: the default set-up with ``features = "2.5d"`` cameras (eq. 18)."""
    return Path(str(resources.files("toolkit") / "data" / "example_25d_system.toml"))


class _Reader:
    """Typed access to a TOML document with key paths in every error."""

    def __init__(self, file: str | None):
        self.file = file

    def fail(self, key: str, msg: str) -> ConfigError:
        return ConfigError(self.file, key, msg)

    def keys(self, d: dict, path: str, allowed: set[str], required: set[str] = frozenset()) -> None:
        for k in d:
            if k not in allowed:
                raise self.fail(_join(path, k), f"unknown key (expected one of: {', '.join(sorted(allowed))})")
        for k in required:
            if k not in d:
                raise self.fail(_join(path, k), "required key is missing")

    def table(self, d: dict, key: str, path: str, required: bool = True) -> dict:
        if key not in d:
            if required:
                raise self.fail(_join(path, key), "required table is missing")
            return {}
        v = d[key]
        if not isinstance(v, dict):
            raise self.fail(_join(path, key), f"must be a table, got {type(v).__name__}")
        return v

    def number(self, d: dict, key: str, path: str, default: Any = ..., positive: bool = False, nonneg: bool = False) -> float:
        if key not in d:
            if default is ...:
                raise self.fail(_join(path, key), "required number is missing")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(_join(path, key), f"must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise self.fail(_join(path, key), f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            raise self.fail(_join(path, key), f"must be ≥ 0, got {v!r}")
        return float(v)

    def vector(self, v: Any, path: str, n: int) -> np.ndarray:
        if not isinstance(v, list) or len(v) != n or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
            raise self.fail(path, f"must be a list of {n} numbers, got {v!r}")
        a = np.array(v, float)
        if not np.all(np.isfinite(a)):
            raise self.fail(path, f"must be finite, got {v!r}")
        return a

    def pose(self, d: dict, key: str, path: str) -> np.ndarray:
        t = self.table(d, key, path)
        p = _join(path, key)
        self.keys(t, p, {"xyz_mm", "rpy_deg"}, {"xyz_mm", "rpy_deg"})
        xyz = self.vector(t["xyz_mm"], _join(p, "xyz_mm"), 3) * 1e-3
        rpy = self.vector(t["rpy_deg"], _join(p, "rpy_deg"), 3) * DEG
        return pose(xyz, rpy)

    def unit_vector(self, v: Any, path: str) -> np.ndarray:
        a = self.vector(v, path, 3)
        n = np.linalg.norm(a)
        if n < 1e-12:
            raise self.fail(path, "must be a non-zero vector")
        return a / n

    def errors(self, d: dict, path: str, sensor: str, table: dict) -> list[ErrorParam]:
        out = []
        for name, rng in d.items():
            p = _join(path, name)
            if name not in table:
                raise self.fail(p, f"unknown error parameter (expected one of: {', '.join(table)})")
            r = self.vector(rng, p, 2)
            if r[0] > r[1]:
                raise self.fail(p, f"range must be [lo, hi] with lo ≤ hi, got {rng!r}")
            self.scale_bounds(p, name, r, rng)
            unit, _, desc = table[name]
            out.append(ErrorParam(sensor, name, float(r[0]), float(r[1]), unit, desc))
        return out


    def scale_bounds(self, path: str, name: str, r: np.ndarray, raw: Any) -> None:
        """A relative error ``*_scale`` makes the true value ``(1 + s)`` times the nominal: ``s ≤ −1`` is a
        focal length, depth or stiffness ≤ 0, not a calibration error."""
        if name.endswith("_scale"):
            for which, v in (("lower", r[0]), ("upper", r[1])):
                if v <= SCALE_ERROR_MIN:
                    raise self.fail(path, f"{which} bound {v:g} must be > {SCALE_ERROR_MIN:g} (a scale error s "
                                          f"multiplies by 1 + s), got {raw!r}")


def _join(path: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def load_system(path: str | Path | None = None) -> System:
    """Load and validate a system file (the shipped default when ``None``).

    Raises
    ------
    ConfigError
        With file, key path and expectation, for any invalid content.
    FileNotFoundError
        If the file does not exist.

    Examples
    --------
    >>> from toolkit.spec import load_system
    >>> system = load_system()          # the shipped default: two cameras and a wrist F/T sensor
    >>> system.name, sorted(system.cameras), system.law.gain
    ('pa10-two-cameras-and-force', ['left', 'right'], 0.1)
    """
    p = Path(path) if path is not None else default_system_path()
    data = read_input_bytes(p)
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(str(p), "", f"not valid TOML: {exc}") from None
    return parse_system(doc, str(p), hashlib.sha256(data).hexdigest())


#: schema tag of design files (:mod:`toolkit.spec.design_file`) and the top-level tables only they have
DESIGN_SCHEMA = "taskfn.design/1"
DESIGN_ONLY_KEYS = ("system", "assumptions", "verdicts", "provenance")


def check_not_a_design(doc: dict, file: str | None) -> None:
    """A document with a system file's schema but a design's tables: the schema is wrong; say so first (the
    tables would otherwise be refused one by one as unknown keys of a system file)."""
    found = [k for k in DESIGN_ONLY_KEYS if k in doc]
    if found:
        raise ConfigError(file, "schema", f"{doc.get('schema')!r} is a system file's schema, but this is a design "
                                          f"file (it has {', '.join(f'[{k}]' for k in found)}); a design file has "
                                          f"schema = {DESIGN_SCHEMA!r}")


def parse_system(doc: dict, file: str | None = None, sha256: str | None = None) -> System:
    """Validate a parsed TOML document and build the :class:`System`."""
    r = _Reader(file)
    if "schema" in doc and doc["schema"] != SCHEMA:     # the wrong kind of file: before its keys are refused
        hint = (" (a design file: taskfn check, contact, document and simulate read design files)"
                if doc["schema"] == DESIGN_SCHEMA and "system" in doc else "")
        raise r.fail("schema", f"must be {SCHEMA!r}, got {doc['schema']!r}{hint}")
    check_not_a_design(doc, file)
    r.keys(doc, "", {"schema", "name", "description", "control", "rates", "combinations", "cameras", "force_sensors"},
           {"schema", "name", "control", "combinations"})
    if not isinstance(doc["name"], str):
        raise r.fail("name", "must be a string")
    gain, interaction = _control(r, doc)
    rates = _rates(r, doc)
    params: list[ErrorParam] = []
    cameras: dict[str, CameraSubsystem] = {}
    for name, c in r.table(doc, "cameras", "", required=False).items():
        cameras[name] = _camera(r, name, c, params)
    forces: dict[str, ForceSubsystem] = {}
    damping: dict[str, np.ndarray] = {}
    dead_zone: dict[str, np.ndarray] = {}
    for name, f in r.table(doc, "force_sensors", "", required=False).items():
        if name in cameras:
            raise r.fail(f"force_sensors.{name}", "a camera already has this name")
        forces[name], damping[name], dead_zone[name] = _force(r, name, f, params)
    if not cameras and not forces:
        raise r.fail("cameras", "the system has no sensor (need at least one camera or force sensor)")
    combos = parse_combinations(r, doc, set(cameras) | set(forces))
    law = ControlLaw(gain=gain, weights=combos, damping=damping, dead_zone=dead_zone, rates=rates,
                     interaction=interaction)
    return System(name=doc["name"], cameras=cameras, force_sensors=forces, law=law, box=ErrorBox(tuple(params)),
                  source=file, source_sha256=sha256, raw=doc)


def _control(r: _Reader, doc: dict) -> tuple[float, str]:
    control = r.table(doc, "control", "")
    r.keys(control, "control", {"gain", "interaction"}, {"gain"})
    gain = r.number(control, "gain", "control", positive=True)
    interaction = control.get("interaction", "desired")
    if interaction not in INTERACTION_CHOICES:
        raise r.fail("control.interaction", f"must be 'desired', 'current' or 'mean', got {interaction!r}")
    return gain, interaction


def _rates(r: _Reader, doc: dict) -> Rates:
    rt = r.table(doc, "rates", "", required=False)
    r.keys(rt, "rates", {"vision_period_ms", "inter_camera_delay_ms", "force_period_ms", "robot_lag_ms"})
    rates = Rates(
        vision_period=r.number(rt, "vision_period_ms", "rates", 80.0, positive=True) * 1e-3,
        inter_camera_delay=r.number(rt, "inter_camera_delay_ms", "rates", 40.0, nonneg=True) * 1e-3,
        force_period=r.number(rt, "force_period_ms", "rates", 10.0, positive=True) * 1e-3,
        robot_lag=r.number(rt, "robot_lag_ms", "rates", 0.0, nonneg=True) * 1e-3,
    )
    if rates.inter_camera_delay >= rates.vision_period:
        raise r.fail("rates.inter_camera_delay_ms", f"must be < vision_period_ms ({rates.vision_period * 1e3:g}), got {rates.inter_camera_delay * 1e3:g}")
    return rates


def parse_combinations(r: _Reader, doc: dict, sensors: set[str]) -> dict[str, dict[str, float]]:
    """The ``[combinations]`` table: named weight sets ``{sensor: κ}``, κ ≥ 0, Σ κ = 1 (eq. 5)."""
    combos = {}
    ct = r.table(doc, "combinations", "")
    if not ct:
        raise r.fail("combinations", "at least one named combination of weights is required")
    for cname, w in ct.items():
        path = f"combinations.{cname}"
        if not isinstance(w, dict) or not w:
            raise r.fail(path, "must be a non-empty table sensor = κ")
        ws = {}
        for s in w:
            if s not in sensors:
                raise r.fail(f"{path}.{s}", f"unknown sensor (expected one of: {', '.join(sorted(sensors))})")
            ws[s] = r.number(w, s, path)
        neg = [f"{s} = {k:g}" for s, k in ws.items() if k < 0]
        if neg:
            raise r.fail(path, f"κ must be ≥ 0 and sum to 1, got {', '.join(neg)}")
        try:
            validate_weights(ws, path)
        except InputError:
            raise r.fail(path, f"κ must be ≥ 0 and sum to 1, got {sum(ws.values()):.6g}") from None
        combos[cname] = ws
    return combos


#: a camera's ``features`` (``points``: 2-D, eq. 16-17; ``2.5d``: from the homography of a planar target, eq. 18)
FEATURE_KINDS = ("points", "2.5d")


#: a 2.5-D target's points may leave their best plane by this fraction of its extent (rms) [-]
PLANAR_RTOL = 1e-4


def _planar_target(r: _Reader, tp: str, P: np.ndarray, cP: np.ndarray) -> None:
    """A 2.5-D target: ≥ 4 points on one plane (rms off it ≤ PLANAR_RTOL × extent), in a configuration that
    fixes a homography (the DLT of the desired image with itself is not degenerate)."""
    from toolkit.errors import NumericsError
    from toolkit.models.homography import homography_dlt

    if P.shape[0] < 4:
        raise r.fail(f"{tp}.points_mm", f"2.5-D features need at least 4 coplanar points, got {P.shape[0]}")
    sv = np.linalg.svd(P - P.mean(axis=0), compute_uv=False)
    rms = sv[2] / np.sqrt(P.shape[0])
    if rms > PLANAR_RTOL * max(sv[0] / np.sqrt(P.shape[0]), 1e-12):
        raise r.fail(f"{tp}.points_mm", f"2.5-D features need coplanar points (out of plane by {rms * 1e3:.3g} mm rms)")
    m = cP[:, :2] / cP[:, 2:3]
    try:
        homography_dlt(m, m)
    except NumericsError:
        raise r.fail(f"{tp}.points_mm", "2.5-D features need points that fix a homography (at least 4, no three of "
                                        "any four on one line)") from None


def _camera(r: _Reader, name: str, c: Any, params: list) -> CameraSubsystem:
    path = f"cameras.{name}"
    if not isinstance(c, dict):
        raise r.fail(path, "must be a table")
    r.keys(c, path, {"intrinsics", "image_size", "pose", "depth", "pixel_noise_px", "teach_images", "target", "errors",
                     "features"}, {"intrinsics", "pose", "target"})
    feats = c.get("features", "points")
    if feats not in FEATURE_KINDS:
        raise r.fail(f"{path}.features", f"must be one of {', '.join(map(repr, FEATURE_KINDS))}, got {feats!r}")
    it = r.table(c, "intrinsics", path)
    ip = f"{path}.intrinsics"
    r.keys(it, ip, {"fx", "fy", "u0", "v0", "skew"}, {"fx", "fy", "u0", "v0"})
    K = Intrinsics(r.number(it, "fx", ip, positive=True), r.number(it, "fy", ip, positive=True),
                   r.number(it, "u0", ip), r.number(it, "v0", ip), r.number(it, "skew", ip, 0.0))
    size = c.get("image_size", [768, 576])
    sz = r.vector(size, f"{path}.image_size", 2)
    if np.any(sz <= 0):
        raise r.fail(f"{path}.image_size", f"must be positive, got {size!r}")
    eTc = r.pose(c, "pose", path)
    depth: Any = c.get("depth", "per-point")
    if depth != "per-point":
        if not isinstance(depth, dict) or set(depth) != {"constant_mm"}:
            raise r.fail(f"{path}.depth", "must be \"per-point\" or { constant_mm = <depth> }")
        depth = r.number(depth, "constant_mm", f"{path}.depth", positive=True) * 1e-3
    noise = r.number(c, "pixel_noise_px", path, 0.0, nonneg=True)
    teach = r.number(c, "teach_images", path, 1.0)
    if teach != int(teach) or teach < 1:
        raise r.fail(f"{path}.teach_images", f"must be an integer ≥ 1 (images averaged to teach s*), got {teach:g}")
    tgt = r.table(c, "target", path)
    tp = f"{path}.target"
    r.keys(tgt, tp, {"pose", "points_mm"}, {"pose", "points_mm"})
    cTo = r.pose(tgt, "pose", tp)
    pts = tgt["points_mm"]
    if not isinstance(pts, list) or len(pts) < 3:
        raise r.fail(f"{tp}.points_mm", f"must be a list of at least 3 points [x, y, z], got {len(pts) if isinstance(pts, list) else pts!r}")
    P = np.array([r.vector(q, f"{tp}.points_mm[{j}]", 3) for j, q in enumerate(pts)]) * 1e-3
    cP = (cTo[:3, :3] @ P.T).T + cTo[:3, 3]
    for j in range(P.shape[0]):
        if cP[j, 2] <= 0:
            raise r.fail(f"{tp}.points_mm[{j}]", f"depth must be > 0 (point behind the camera), got z = {cP[j, 2] * 1e3:.1f} mm")
        u, v = np.asarray(normalized_to_pixel(K.matrix(), project(cP[j])), float).reshape(-1)[:2]
        if not (0 <= u <= sz[0] and 0 <= v <= sz[1]):
            raise r.fail(f"{tp}.points_mm[{j}]", f"projects outside the {int(sz[0])}×{int(sz[1])} image at the desired pose (u={u:.0f}, v={v:.0f} px)")
    cam = CameraSubsystem(name, K, eTc, cTo, P, (int(sz[0]), int(sz[1])), depth, noise, feats, teach_images=int(teach))
    if feats == "points":
        L = np.asarray(cam.matrices()["L_hat_star"])
        rk = numerical_rank(L, 1e-8)
        if rk < 6:
            raise r.fail(path, f"L* has rank {rk} < 6 (collinear or too few target points)")
    else:
        _planar_target(r, tp, P, cP)
    params.extend(r.errors(r.table(c, "errors", path, required=False), f"{path}.errors", name, CAMERA_ERRORS))
    return cam


def _force(r: _Reader, name: str, f: Any, params: list) -> tuple[ForceSubsystem, np.ndarray, np.ndarray]:
    """A force sensor, its damping ``B`` (diagonal) and its dead-zone (the latter two go to the law)."""
    path = f"force_sensors.{name}"
    if not isinstance(f, dict):
        raise r.fail(path, "must be a table")
    r.keys(f, path, {"pose", "damping", "dead_zone", "noise", "contact", "errors"}, {"pose", "damping", "contact"})
    eTf = r.pose(f, "pose", path)

    def six(key: str, names: tuple[str, str], required: bool, positive: bool) -> np.ndarray:
        t = r.table(f, key, path, required=required)
        p = f"{path}.{key}"
        if not t:
            return np.zeros(6)
        r.keys(t, p, set(names), set(names))
        a = r.number(t, names[0], p, positive=positive, nonneg=True)
        b = r.number(t, names[1], p, positive=positive, nonneg=True)
        return np.array([a] * 3 + [b] * 3)

    B = six("damping", ("force_Ns_per_m", "torque_Nms_per_rad"), True, True)
    dz = six("dead_zone", ("force_N", "torque_Nm"), False, False)
    noise = six("noise", ("force_N", "torque_Nm"), False, False)
    ct = r.table(f, "contact", path)
    cp = f"{path}.contact"
    r.keys(ct, cp, {"model", "normal", "stiffness_N_per_m", "points", "friction", "work_piece"}, {"model"})
    model = ct["model"]
    mu = r.number(ct, "friction", cp, 0.0, nonneg=True)
    wp = _work_piece(r, r.table(ct, "work_piece", cp, required=False), f"{cp}.work_piece")
    if model == "point":
        r.keys(ct, cp, {"model", "normal", "stiffness_N_per_m", "friction", "work_piece"}, {"normal", "stiffness_N_per_m"})
        n = r.unit_vector(ct["normal"], f"{cp}.normal")
        k = r.number(ct, "stiffness_N_per_m", cp, positive=True)
        contact = ContactModel("point", (ContactPoint((0.0, 0.0, 0.0), tuple(n), k),), mu, wp)
    elif model == "multi-point":
        r.keys(ct, cp, {"model", "points", "friction", "work_piece"}, {"points"})
        pts = ct["points"]
        if not isinstance(pts, list) or not pts:
            raise r.fail(f"{cp}.points", "must be a non-empty list of { position_mm, normal, stiffness_N_per_m }")
        cps = []
        for j, q in enumerate(pts):
            qp = f"{cp}.points[{j}]"
            if not isinstance(q, dict):
                raise r.fail(qp, "must be a table")
            r.keys(q, qp, {"position_mm", "normal", "stiffness_N_per_m"}, {"position_mm", "normal", "stiffness_N_per_m"})
            cps.append(ContactPoint(tuple(r.vector(q["position_mm"], f"{qp}.position_mm", 3) * 1e-3),
                                    tuple(r.unit_vector(q["normal"], f"{qp}.normal")),
                                    r.number(q, "stiffness_N_per_m", qp, positive=True)))
        contact = ContactModel("multi-point", tuple(cps), mu, wp)
    else:
        raise r.fail(f"{cp}.model", f"must be 'point' or 'multi-point', got {model!r}")
    params.extend(r.errors(r.table(f, "errors", path, required=False), f"{path}.errors", name, FORCE_ERRORS))
    return ForceSubsystem(name, eTf, contact, tuple(noise)), B, dz


#: keys of ``contact.work_piece`` [mm] and the :class:`PegInHole` fields they set
_WORK_PIECE_KEYS = {"peg_side_mm": "peg_side", "tip_offset_mm": "tip_offset", "chamfer_mm": "chamfer",
                    "clearance_mm": "clearance", "insertion_depth_mm": "insertion_depth", "hole_depth_mm": "hole_depth"}


def _work_piece(r: _Reader, t: dict, path: str) -> PegInHole:
    """The optional ``contact.work_piece`` table (mm); missing keys keep :class:`PegInHole`'s defaults (§5.2)."""
    r.keys(t, path, set(_WORK_PIECE_KEYS))
    vals = {f: r.number(t, k, path, positive=(k != "clearance_mm"), nonneg=True) * 1e-3
            for k, f in _WORK_PIECE_KEYS.items() if k in t}
    wp = PegInHole(**vals)
    if wp.insertion_depth > wp.hole_depth:
        raise r.fail(f"{path}.insertion_depth_mm", f"must be ≤ hole_depth_mm = {wp.hole_depth * 1e3:g}")
    return wp

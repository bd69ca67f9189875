"""Design files (TOML): the contract between the analyses and the simulation.

A *design* is what a controller needs to run the paper's law
``v_r = −λ Σ κ_i ê_i`` (eq. 10-11) on one robot: the gain λ (or an adaptive
law λ(‖e‖∞)), the weights κ_i of every named combination, the damping ``B``
and dead-zone of every force sensor (eq. 26, 28, §5.2), the sample rates and
delays — plus the *assumptions* it was verified under (error box, stiffness
and friction ranges), the *verdicts* (each gain with the bound it satisfies
and the margin it leaves) and its *provenance* (taskfn version, hash of the
system file). The system description itself is embedded (``[system]``), so
a design file is self-contained: ``sims/`` needs nothing else.

:func:`load_design` accepts either a design file (``schema =
"taskfn.design/1"``) or a plain system file (``schema = "taskfn.system/1"``);
for the latter the design is the system's own values, with no verdicts.

The format is documented in ``docs/design-file.md``. Every error is a
:class:`toolkit.errors.ConfigError` naming the file and the key path;
unknown keys are rejected.

Conventions: damping ``B`` is the diagonal ``[b_x, b_y, b_z, b_rx, b_ry,
b_rz]`` in N·s/m and N·m·s/rad of the *velocity = force / damping* law
(``C = B⁻¹``, eq. 26); dead-zones are ``[N ×3, N·m ×3]``; gains are in 1/s.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolkit._version import __version__
from toolkit.errors import ConfigError
from toolkit.io import read_input_bytes, write_text_atomic
from toolkit.paper.calibration import ErrorBox, ErrorParam
from toolkit.paper.law import INTERACTION_CHOICES, ControlLaw, Rates
from toolkit.paper.system import System

from .system_file import DESIGN_SCHEMA, _Reader, check_not_a_design, parse_combinations, parse_system
from .system_file import SCHEMA as SYSTEM_SCHEMA

#: Schema tag of design files written by this version (defined in system_file, whose errors name it).
SCHEMA = DESIGN_SCHEMA

_TOP_KEYS = {"schema", "name", "description", "control", "combinations", "force_sensors", "rates",
             "assumptions", "verdicts", "provenance", "system"}
_ASSUMPTION_KEYS = {"error_box", "samples", "method", "seed", "worst_cases", "stiffness_N_per_m", "friction",
                    "normal_force_N", "initial_error_px", "convergence_px", "compute_delay_steps", "kappa_min",
                    "max_contact_force_N", "position_mismatch_mm", "approach_error_mm", "approach_envelope", "notes"}
#: how a verdict's value compares with its bound when it holds (``value < bound``, …); computed by check and tune
#: and shown in the verdict tables, not written to design files (a file that has it is still read)
VERDICT_SENSES = ("<", "≤", ">", "≥")
_VERDICT_KEYS = {"condition", "holds", "value", "bound", "margin", "relative_margin", "unit", "kind", "note", "sense",
                 "peak_force_N", "force_margin_N", "envelope_lateral_mm", "envelope_height_mm", "envelope_tilt_deg"}
_PROVENANCE_KEYS = {"taskfn_version", "system_file", "system_sha256", "embedded_system_sha256", "created",
                    "command", "solver"}


#: fields of the controller (:class:`ControlLaw`) that :meth:`Design.replace` routes to the law
_LAW_FIELDS = {"gain", "adaptive", "weights", "damping", "dead_zone", "rates", "interaction"}


@dataclass(frozen=True, eq=False)
class Design:
    """A validated design (see the module docstring and ``docs/design-file.md``).

    The controller's parameters live in ONE object, :attr:`law` (the
    embedded system's :class:`~toolkit.paper.law.ControlLaw`), read alike by
    the analyses (``design.system.evaluate`` gives the ``M`` matrices this
    controller produces), by ``taskfn check`` and by the simulation.
    ``gain``, ``adaptive``, ``weights``, ``damping``, ``dead_zone`` and
    ``rates`` are read-only views of it.

    Attributes
    ----------
    system : System
        The embedded system (sensors, targets, error box) under this
        design's controller (``system.law``).
    assumptions : dict
        What the verdicts were computed under (see docs).
    verdicts : dict name → dict
        Each ``{"condition", "holds", "value", "bound", "margin", …}``.
    provenance : dict
    name, description : str
    source : str or None
        File it was loaded from.
    """

    system: System
    assumptions: dict = field(default_factory=dict)
    verdicts: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    name: str = ""
    description: str = ""
    source: str | None = None

    # -- the controller (views of system.law) --------------------------------
    @property
    def law(self) -> ControlLaw:
        """The controller's parameters (λ, κ, B, dead-zones, rates, interaction)."""
        return self.system.law

    @property
    def gain(self) -> float:
        """Fixed gain λ [1/s] (eq. 10)."""
        return self.law.gain

    @property
    def adaptive(self) -> dict | None:
        """``{"lambda_0", "lambda_inf", "slope_0"}`` of :func:`toolkit.paper.law.adaptive_gain`, or None."""
        return self.law.adaptive

    @property
    def weights(self) -> dict[str, dict[str, float]]:
        """``{combination: {sensor: κ}}``."""
        return self.law.weights

    @property
    def damping(self) -> dict[str, np.ndarray]:
        """``{force sensor: (6,) diagonal of B}`` [N·s/m ×3, N·m·s/rad ×3]."""
        return self.law.damping

    @property
    def dead_zone(self) -> dict[str, np.ndarray]:
        """``{force sensor: (6,) thresholds}`` [N ×3, N·m ×3]."""
        return self.law.dead_zone

    @property
    def rates(self) -> Rates:
        return self.law.rates

    def error_box(self) -> ErrorBox:
        """The calibration-error box of the assumptions (the system's box if absent)."""
        eb = self.assumptions.get("error_box")
        if not eb:
            return self.system.box
        params = []
        for p in self.system.box.params:
            lo, hi = eb.get(p.key, (0.0, 0.0))
            params.append(ErrorParam(p.sensor, p.name, float(lo), float(hi), p.unit, p.description))
        return ErrorBox(tuple(params))

    def to_dict(self) -> dict:
        """The TOML document of this design (plain Python types)."""
        doc: dict[str, Any] = {"schema": SCHEMA, "name": self.name}
        if self.description:
            doc["description"] = self.description
        ctl: dict[str, Any] = {"gain": float(self.gain)}
        if self.adaptive is not None:
            ctl["adaptive"] = {k: float(self.adaptive[k]) for k in ("lambda_0", "lambda_inf", "slope_0")}
        if self.law.interaction != self.system.raw.get("control", {}).get("interaction", "desired"):
            ctl["interaction"] = self.law.interaction
        doc["control"] = ctl
        doc["combinations"] = {c: {s: float(k) for s, k in w.items()} for c, w in self.weights.items()}
        if self.damping:
            doc["force_sensors"] = {f: {"damping": [float(x) for x in self.damping[f]],
                                        "dead_zone": [float(x) for x in self.dead_zone[f]]} for f in self.damping}
        doc["rates"] = rates_to_dict(self.rates)
        if self.assumptions:
            doc["assumptions"] = _plain(self.assumptions)
        if self.verdicts:       # `sense` is computed with each verdict, not stored: files stay readable by older readers
            doc["verdicts"] = _plain({k: {kk: x for kk, x in v.items() if kk != "sense"} for k, v in self.verdicts.items()})
        if self.provenance:
            doc["provenance"] = _plain(self.provenance)
        doc["system"] = _plain(self.system.raw)
        return doc

    def replace(self, **changes: Any) -> Design:
        """A copy with fields changed.

        Controller fields (``gain``, ``adaptive``, ``weights``, ``damping``,
        ``dead_zone``, ``rates``, ``interaction``) change :attr:`law` (and so
        the ``M`` the embedded system evaluates); the others change the design.
        """
        law_changes = {k: changes.pop(k) for k in list(changes) if k in _LAW_FIELDS}
        d = dataclasses.replace(self, **changes) if changes else self
        if law_changes:
            if "weights" in law_changes:
                law_changes["weights"] = {c: dict(w) for c, w in law_changes["weights"].items()}
            for k in ("damping", "dead_zone"):
                if k in law_changes:
                    law_changes[k] = {n: np.asarray(v, float).copy() for n, v in law_changes[k].items()}
            d = dataclasses.replace(d, system=d.system.with_law(d.law.replace(**law_changes)))
        return d


def rates_to_dict(r: Rates) -> dict[str, float]:
    """Rates in file units (ms keys)."""
    return {"vision_period_ms": r.vision_period * 1e3, "inter_camera_delay_ms": r.inter_camera_delay * 1e3,
            "force_period_ms": r.force_period * 1e3, "robot_lag_ms": r.robot_lag * 1e3}


def _plain(x: Any) -> Any:
    """Convert numpy scalars/arrays and tuples to TOML-writable Python types; drop ``None``."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items() if v is not None}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_plain(v) for v in list(x)]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x)
    return x


def embedded_hash(raw: Mapping) -> str:
    """SHA-256 of the canonical JSON of an embedded system document."""
    return hashlib.sha256(json.dumps(_plain(raw), sort_keys=True, ensure_ascii=False).encode()).hexdigest()


def design_from_system(system: System) -> Design:
    """The design a system file implies: its own values, no verdicts."""
    forces = system.force_sensors
    assumptions: dict[str, Any] = {"error_box": {p.key: [p.lo, p.hi] for p in system.box.params}}
    ks, mus = [], []
    for n, f in forces.items():
        k = [c.stiffness for c in f.contact.points]
        sc = [(p.lo, p.hi) for p in system.box.params if p.sensor == n and p.name == "stiffness_scale"]
        lo, hi = sc[0] if sc else (0.0, 0.0)
        ks += [min(k) * (1 + lo), max(k) * (1 + hi)]
        mus.append(f.contact.friction)
    if forces:
        assumptions["stiffness_N_per_m"] = [min(ks), max(ks)]
        assumptions["friction"] = [min(mus), max(mus)]
    prov = {"taskfn_version": __version__, "system_file": system.source or "", "system_sha256": system.source_sha256 or ""}
    return Design(system=system, assumptions=assumptions, verdicts={}, provenance=_plain(prov),
                  name=system.name, description=str(system.raw.get("description", "")), source=system.source)


def load_design(path: str | Path) -> Design:
    """Load and validate a design file, or a plain system file.

    Raises
    ------
    ConfigError
        With file, key path and expectation, for any invalid content.
    FileNotFoundError

    Examples
    --------
    >>> from toolkit.spec import default_system_path, load_design
    >>> d = load_design(default_system_path())   # a system file: the design it implies
    >>> d.gain, d.weights["insertion"], d.law is d.system.law
    (0.1, {'right': 0.5, 'wrist': 0.5}, True)
    """
    p = Path(path)
    data = read_input_bytes(p)
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(str(p), "", f"not valid TOML: {exc}") from None
    schema = doc.get("schema")
    if schema == SYSTEM_SCHEMA:
        return design_from_system(parse_system(doc, str(p), hashlib.sha256(data).hexdigest()))
    d = parse_design(doc, str(p))
    return dataclasses.replace(d, source=str(p))


#: top-level keys only a system file has (a design embeds its system in [system])
_SYSTEM_ONLY_KEYS = ("cameras",)


def parse_design(doc: dict, file: str | None = None) -> Design:
    """Validate a parsed design document and build the :class:`Design`."""
    r = _Reader(file)
    if "schema" not in doc:
        raise r.fail("schema", f"required key is missing (expected {SCHEMA!r} or {SYSTEM_SCHEMA!r})")
    if doc["schema"] == SYSTEM_SCHEMA:
        check_not_a_design(doc, file)
    if doc["schema"] != SCHEMA:
        raise r.fail("schema", f"must be {SCHEMA!r} (or {SYSTEM_SCHEMA!r} for a system file), got {doc['schema']!r}")
    sys_keys = [k for k in _SYSTEM_ONLY_KEYS if k in doc]
    if sys_keys and "system" not in doc:
        raise r.fail("schema", f"{SCHEMA!r} is a design file's schema, but this is a system file (it has "
                               f"{', '.join(f'[{k}]' for k in sys_keys)} and no [system]); a system file has "
                               f"schema = {SYSTEM_SCHEMA!r}")
    r.keys(doc, "", _TOP_KEYS, {"schema", "name", "control", "combinations", "system"})
    if not isinstance(doc["name"], str):
        raise r.fail("name", "must be a string")
    desc = doc.get("description", "")
    if not isinstance(desc, str):
        raise r.fail("description", "must be a string")

    # -- the embedded system: validated exactly like a system file ------
    sysdoc = r.table(doc, "system", "")
    try:
        base = parse_system(sysdoc, file, None)
    except ConfigError as exc:
        raise ConfigError(file, f"system.{exc.key}" if exc.key else "system", exc.message) from None

    gain, adaptive, interaction = _design_control(r, doc, base)
    weights = parse_combinations(r, doc, set(base.subsystems))
    damping, dz = _design_forces(r, doc, base)
    law = ControlLaw(gain=gain, weights=weights, damping=damping, dead_zone=dz, rates=_design_rates(r, doc, base),
                     interaction=interaction, adaptive=adaptive)

    assumptions = _assumptions(r, r.table(doc, "assumptions", "", required=False), base)
    verdicts = _verdicts(r, r.table(doc, "verdicts", "", required=False))
    prov = r.table(doc, "provenance", "", required=False)
    r.keys(prov, "provenance", _PROVENANCE_KEYS)
    for k, v in prov.items():
        if not isinstance(v, str):
            raise r.fail(f"provenance.{k}", f"must be a string, got {v!r}")
    return Design(system=base.with_law(law), assumptions=assumptions, verdicts=verdicts, provenance=dict(prov),
                  name=doc["name"], description=desc, source=file)


def _design_control(r: _Reader, doc: dict, base: System) -> tuple[float, dict | None, str]:
    """``[control]``: gain, optional adaptive law, optional interaction choice (default: the system's)."""
    ctl = r.table(doc, "control", "")
    r.keys(ctl, "control", {"gain", "adaptive", "interaction"}, {"gain"})
    gain = r.number(ctl, "gain", "control", positive=True)
    adaptive = None
    if "adaptive" in ctl:
        a = r.table(ctl, "adaptive", "control")
        r.keys(a, "control.adaptive", {"lambda_0", "lambda_inf", "slope_0"}, {"lambda_0", "lambda_inf", "slope_0"})
        adaptive = {k: r.number(a, k, "control.adaptive", positive=True) for k in ("lambda_0", "lambda_inf", "slope_0")}
    interaction = ctl.get("interaction", base.law.interaction)
    if interaction not in INTERACTION_CHOICES:
        raise r.fail("control.interaction", f"must be 'desired', 'current' or 'mean', got {interaction!r}")
    return gain, adaptive, interaction


def _design_forces(r: _Reader, doc: dict, base: System) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``[force_sensors.<name>]``: damping and dead-zone (default: the embedded system's)."""
    ft = r.table(doc, "force_sensors", "", required=False)
    damping: dict[str, np.ndarray] = {}
    dz: dict[str, np.ndarray] = {}
    for n in ft:
        if n not in base.force_sensors:
            raise r.fail(f"force_sensors.{n}", f"unknown force sensor (expected one of: {', '.join(sorted(base.force_sensors)) or 'none'})")
    for n in base.force_sensors:
        path = f"force_sensors.{n}"
        t = ft.get(n)
        if t is None:
            damping[n], dz[n] = base.law.damping[n].copy(), base.law.dead_zone[n].copy()
            continue
        if not isinstance(t, dict):
            raise r.fail(path, "must be a table")
        r.keys(t, path, {"damping", "dead_zone"}, {"damping"})
        B = r.vector(t["damping"], f"{path}.damping", 6)
        if np.any(B <= 0):
            raise r.fail(f"{path}.damping", f"every damping must be > 0 [N·s/m ×3, N·m·s/rad ×3], got {t['damping']!r}")
        D = r.vector(t.get("dead_zone", list(map(float, base.law.dead_zone[n]))), f"{path}.dead_zone", 6)
        if np.any(D < 0):
            raise r.fail(f"{path}.dead_zone", f"every threshold must be ≥ 0 [N ×3, N·m ×3], got {t['dead_zone']!r}")
        damping[n], dz[n] = B, D
    return damping, dz


def _design_rates(r: _Reader, doc: dict, base: System) -> Rates:
    """``[rates]`` (default: the embedded system's)."""
    rt = r.table(doc, "rates", "", required=False)
    r.keys(rt, "rates", {"vision_period_ms", "inter_camera_delay_ms", "force_period_ms", "robot_lag_ms"})
    b = base.rates
    rates = Rates(
        vision_period=r.number(rt, "vision_period_ms", "rates", b.vision_period * 1e3, positive=True) * 1e-3,
        inter_camera_delay=r.number(rt, "inter_camera_delay_ms", "rates", b.inter_camera_delay * 1e3, nonneg=True) * 1e-3,
        force_period=r.number(rt, "force_period_ms", "rates", b.force_period * 1e3, positive=True) * 1e-3,
        robot_lag=r.number(rt, "robot_lag_ms", "rates", b.robot_lag * 1e3, nonneg=True) * 1e-3,
    )
    if rates.inter_camera_delay >= rates.vision_period:
        raise r.fail("rates.inter_camera_delay_ms", f"must be < vision_period_ms ({rates.vision_period * 1e3:g})")
    return rates


def _range(r: _Reader, v: Any, path: str, nonneg: bool = False) -> list[float]:
    a = r.vector(v, path, 2)
    if a[0] > a[1]:
        raise r.fail(path, f"range must be [lo, hi] with lo ≤ hi, got {v!r}")
    if nonneg and a[0] < 0:
        raise r.fail(path, f"must be ≥ 0, got {v!r}")
    return [float(a[0]), float(a[1])]


def _error_box(r: _Reader, eb: dict, base: System) -> dict[str, list[float]]:
    """``[assumptions.error_box]``: ``"sensor.param" = [lo, hi]`` for known parameters."""
    known = set(base.box.keys)
    box = {}
    for k, v in eb.items():
        if k not in known:
            raise r.fail(f"assumptions.error_box.{k}", f"unknown error parameter (expected one of: {', '.join(base.box.keys)})")
        box[k] = _range(r, v, f'assumptions.error_box."{k}"')
        r.scale_bounds(f'assumptions.error_box."{k}"', k.rpartition(".")[2], np.array(box[k]), v)
    return box


def _assumptions(r: _Reader, a: dict, base: System) -> dict:
    p = "assumptions"
    r.keys(a, p, _ASSUMPTION_KEYS)
    out: dict[str, Any] = {}
    if "error_box" in a:
        out["error_box"] = _error_box(r, r.table(a, "error_box", p), base)
    for k in ("samples", "seed", "worst_cases", "compute_delay_steps"):
        if k in a:
            v = a[k]
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise r.fail(f"{p}.{k}", f"must be an integer ≥ 0, got {v!r}")
            out[k] = v
    if "method" in a:
        if a["method"] not in ("sobol", "lhs", "random"):
            raise r.fail(f"{p}.method", f"must be 'sobol', 'lhs' or 'random', got {a['method']!r}")
        out["method"] = a["method"]
    for k in ("stiffness_N_per_m", "friction"):
        if k in a:
            out[k] = _range(r, a[k], f"{p}.{k}", nonneg=True)
    for k in ("normal_force_N", "initial_error_px", "convergence_px", "kappa_min", "position_mismatch_mm",
              "approach_error_mm"):
        if k in a:
            out[k] = r.number(a, k, p, nonneg=True)
    if "max_contact_force_N" in a:
        out["max_contact_force_N"] = r.number(a, "max_contact_force_N", p, positive=True)
    if "approach_envelope" in a:
        env, ep = r.table(a, "approach_envelope", p), f"{p}.approach_envelope"
        r.keys(env, ep, {"lateral_mm", "height_mm", "tilt_deg"})
        out["approach_envelope"] = {k: r.number(env, k, ep, nonneg=True) for k in env}
    if "notes" in a:
        if not isinstance(a["notes"], list) or not all(isinstance(s, str) for s in a["notes"]):
            raise r.fail(f"{p}.notes", "must be a list of strings")
        out["notes"] = list(a["notes"])
    return out


def _verdicts(r: _Reader, v: dict) -> dict:
    out = {}
    for name, t in v.items():
        path = f"verdicts.{name}"
        if not isinstance(t, dict):
            raise r.fail(path, "must be a table")
        r.keys(t, path, _VERDICT_KEYS, {"condition", "holds"})
        if not isinstance(t["condition"], str):
            raise r.fail(f"{path}.condition", "must be a string")
        if not isinstance(t["holds"], bool):
            raise r.fail(f"{path}.holds", f"must be true or false, got {t['holds']!r}")
        d: dict[str, Any] = {"condition": t["condition"], "holds": t["holds"]}
        for k in ("value", "bound", "margin", "relative_margin", "peak_force_N", "force_margin_N",
                  "envelope_lateral_mm", "envelope_height_mm", "envelope_tilt_deg"):
            if k in t:
                d[k] = r.number(t, k, path)
        for k in ("unit", "kind", "note"):
            if k in t:
                if not isinstance(t[k], str):
                    raise r.fail(f"{path}.{k}", "must be a string")
                d[k] = t[k]
        if "sense" in t:
            if t["sense"] not in VERDICT_SENSES:
                raise r.fail(f"{path}.sense", f"must be one of {', '.join(VERDICT_SENSES)}, got {t['sense']!r}")
            d["sense"] = t["sense"]
        out[name] = d
    return out


_HEADER = """\
# taskfn design file ({schema}) — the contract between analysis and simulation.
# Written by taskfn {version} on {created}. Format: docs/design-file.md.
# Units: gains in 1/s; damping [N·s/m ×3, N·m·s/rad ×3] (velocity = force / damping,
# C = B⁻¹, eq. 26); dead-zones [N ×3, N·m ×3]; rates in ms. Each [verdicts.*] entry
# gives the bound a value satisfies and the margin it leaves. Edit by hand, then run
# `taskfn check` on the file to re-verify it.
"""


_NUM_ARRAY = re.compile(r"\[\n((?:    [-+0-9.eEinfa]+,\n)+)\]")


def _compact_arrays(text: str) -> str:
    """Put arrays of numbers on one line (tomli_w writes one element per line)."""
    return _NUM_ARRAY.sub(lambda m: "[" + ", ".join(x.strip().rstrip(",") for x in m.group(1).splitlines()) + "]", text)


def save_design(design: Design, path: str | Path) -> Path:
    """Write a design atomically (temp file in the same folder + ``os.replace``).

    The written file loads back to an equal design (:func:`load_design`).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from toolkit.spec import default_system_path, load_design
    >>> d = load_design(default_system_path()).replace(gain=0.05)
    >>> out = save_design(d, pathlib.Path(tempfile.mkdtemp()) / "design.toml")
    >>> load_design(out).gain
    0.05
    """
    import tomli_w

    doc = design.to_dict()
    text = _compact_arrays(tomli_w.dumps(doc))
    # refuse to write what we could not read back
    parse_design(tomllib.loads(text), str(path))
    created = design.provenance.get("created") or _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    text = _HEADER.format(schema=SCHEMA, version=__version__, created=created) + "\n" + text
    p = Path(path)
    write_text_atomic(p, text)
    return p


def finite(x: float) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)

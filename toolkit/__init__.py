"""taskfn: design toolkit for robot control with disparate multiple sensors.

Implements the task-function method of Malis, Morel & Chaumette, "Robot
Control Using Disparate Multiple Sensors" (IJRR 2001): per-sensor task
functions combined by the block pseudo-inverse (eq. 5), the control law
v_r = -λ ê (eq. 10) and the per-subsystem positivity conditions (eq. 13-17,
26-27).

The public API is this module's ``__all__``; the sub-packages are the layers
of ``docs/architecture.md`` (``models`` → ``paper`` → ``spec`` → ``native`` →
``analysis`` → ``study`` → ``present`` → ``cli``), each importing only the
ones before it. Names are loaded on first use, so ``import toolkit`` is cheap.

Examples
--------
>>> import toolkit as tf
>>> system = tf.load_system()              # the paper's two-camera + force set-up
>>> sorted(system.subsystems)
['left', 'right', 'wrist']
>>> M = system.evaluate(system.box.nominal()[None, :])
>>> bool(tf.lambda_min_sym(M["cover"])[0] >= tf.DEFAULT_MARGIN)
True
"""

from __future__ import annotations

import importlib
from typing import Any

from ._version import __version__

#: public name → "module:attribute" (loaded lazily, PEP 562)
_API: dict[str, str] = {
    # files
    "load_system": "toolkit.spec.system_file:load_system",
    "parse_system": "toolkit.spec.system_file:parse_system",
    "default_system_path": "toolkit.spec.system_file:default_system_path",
    "load_design": "toolkit.spec.design_file:load_design",
    "save_design": "toolkit.spec.design_file:save_design",
    "design_from_system": "toolkit.spec.design_file:design_from_system",
    # the model and the paper's equations
    "System": "toolkit.paper.system:System",
    "Rates": "toolkit.paper.law:Rates",
    "ControlLaw": "toolkit.paper.law:ControlLaw",
    "Design": "toolkit.spec.design_file:Design",
    "ErrorBox": "toolkit.paper.calibration:ErrorBox",
    "ErrorParam": "toolkit.paper.calibration:ErrorParam",
    "closed_loop_matrix": "toolkit.paper.combination:closed_loop_matrix",
    "lambda_min_sym": "toolkit.paper.positivity:lambda_min_sym",
    "min_real_eig": "toolkit.paper.positivity:min_real_eig",
    "classify": "toolkit.paper.positivity:classify",
    "holds": "toolkit.paper.positivity:holds",
    "DEFAULT_MARGIN": "toolkit.paper.positivity:DEFAULT_MARGIN",
    # analyses
    "run_sweep": "toolkit.analysis.sweeps:run_sweep",
    "grid_design": "toolkit.analysis.sweeps:grid_design",
    "sample_design": "toolkit.analysis.sweeps:sample_design",
    "open_results": "toolkit.analysis.sweeps:open_results",
    "evaluate_margins": "toolkit.analysis.sweeps:evaluate_margins",
    "worst_case": "toolkit.analysis.robust.worstcase:worst_case",
    "radius": "toolkit.analysis.robust.radius:robustness_radius",
    "certify": "toolkit.analysis.robust.certify:certify",
    "domain": "toolkit.analysis.robust.domain:convergence_domain",
    # studies
    "tune": "toolkit.study.tune:tune",
    "TuneOptions": "toolkit.study.options:TuneOptions",
    "check": "toolkit.study.check:check",
    "insertion_study": "toolkit.study.contact:insertion_study",
    "predict_insertion": "toolkit.analysis.contact_phase:predict",
    "vision_task": "toolkit.study.contact:vision_task",
    "insertion_start": "toolkit.study.contact:insertion_start",
    # presentation
    "report": "toolkit.present.report:build_report",
    "render_report": "toolkit.present.report:render_report",
    "document": "toolkit.present.document:build_document",
    # errors
    "TaskfnError": "toolkit.errors:TaskfnError",
    "ConfigError": "toolkit.errors:ConfigError",
    "InputError": "toolkit.errors:InputError",
    "NumericsError": "toolkit.errors:NumericsError",
    "SolverError": "toolkit.errors:SolverError",
    "SimulationError": "toolkit.errors:SimulationError",
    "CodegenError": "toolkit.errors:CodegenError",
}

__all__ = ["__version__", *sorted(_API), "simulate"]


def simulate(*args: Any, **kwargs: Any) -> Any:
    """Run a DART PA-10 scenario on a design: :func:`sims.simulate` (same arguments)."""
    import sims

    return sims.simulate(*args, **kwargs)


def __getattr__(name: str) -> Any:
    target = _API.get(name)
    if target is None:
        raise AttributeError(f"module 'toolkit' has no attribute {name!r}")
    module, _, attr = target.partition(":")
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))

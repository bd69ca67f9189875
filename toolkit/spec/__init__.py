"""Layer 3 — specifications: the system file (sensors, targets, the
calibration-error box) and the design file (the controller's parameters, the
assumptions they were verified under, the verdicts and provenance), their
TOML schema and validation with key-path errors.

May import: :mod:`toolkit.paper`, :mod:`toolkit.models`, :mod:`toolkit.errors`,
:mod:`toolkit.io`. It parses files into the paper's objects and knows no
analysis; the analyses (layer 5) may read files, e.g. for remote sweep
workers. Layer numbers follow the import order of ``docs/architecture.md``.
"""

from .design_file import Design, design_from_system, load_design, parse_design, save_design
from .system_file import default_system_path, load_system, parse_system

__all__ = [
    "Design",
    "default_system_path",
    "design_from_system",
    "load_design",
    "load_system",
    "parse_design",
    "parse_system",
    "save_design",
]

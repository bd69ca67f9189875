"""Layer 4 — specifications: the system file (sensors, targets, the
calibration-error box) and the design file (the controller's parameters, the
assumptions they were verified under, the verdicts and provenance), their
TOML schema and validation with key-path errors.

May import: :mod:`toolkit.paper`, :mod:`toolkit.models`, :mod:`toolkit.errors`,
:mod:`toolkit.io`. It parses files into the paper's objects and knows no
analysis (so the analyses, below it in ``ARCHITECTURE.md``'s table but above it
in the import order, can read files for remote workers).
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

"""Presentation: results turned into what a reader sees.

* :mod:`.report` — the stability report (``taskfn report``) as a JSON-able
  dict and its rich rendering.
* :mod:`.robust_reports` — JSON-able summaries of the robustness analyses
  (worst case, radius, certified cells, convergence domain).
* :mod:`.document` — the design document: Markdown and a self-contained HTML
  page with the equations, assumptions, maps, margins and tuned gains.
* :mod:`.robust_plots`, :mod:`.sweep_plots`, :mod:`.tuning_plots` — figures
  (matplotlib, headless), written atomically.

May import: :mod:`toolkit.study`, :mod:`toolkit.analysis`,
:mod:`toolkit.native`, :mod:`toolkit.spec`, :mod:`toolkit.paper`,
:mod:`toolkit.models` and the base modules :mod:`toolkit.errors`,
:mod:`toolkit.io`, :mod:`toolkit._version`; numpy, matplotlib, rich,
markdown-it-py, sympy, xarray. Never :mod:`toolkit.cli`: the commands call
this layer, not the reverse. It computes nothing new — every number shown
comes from a lower layer.

The package itself exports nothing (import the sub-modules), so that importing
one renderer does not load matplotlib.
"""

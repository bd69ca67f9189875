"""Native back ends: the model's ``M(θ)`` evaluated fast, or bounded over boxes.

* :mod:`.walker` — one walk over a CasADi SX Function's instruction list, as
  typed operations (the one walk the C generator, the batched numpy model and
  the affine evaluator translate).
* :mod:`.codegen` — C generated from the model's named ``casadi.Function``,
  vectorised across points and compiled (kernels in ``c/``); any failure
  raises :class:`toolkit.errors.CodegenError` and callers fall back to CasADi.
* :mod:`.evaluate` — the margins ``λ_min(sym M)`` and ``min Re eig M`` of
  every subsystem and combination at many calibration errors θ, behind one
  interface (``compiled``, ``compiled-exact``, ``casadi``, ``numpy``,
  ``loop``, ``auto``).
* :mod:`.affine` — affine arithmetic over the same instruction list, batched
  over boxes of θ (used to certify cells).

May import: :mod:`toolkit.spec`, :mod:`toolkit.paper`, :mod:`toolkit.models`
and the base modules :mod:`toolkit.errors`, :mod:`toolkit.io`,
:mod:`toolkit._version`; numpy, casadi, a C compiler at run time. Never
:mod:`toolkit.analysis` or anything above it.
"""

"""Layer 5 — analyses: what the paper's matrices ``M_i`` (eq. 15, 17, 26)
imply for a real controller, over the whole calibration-error box.

* :mod:`.sampled` — sampled-data limits of the gain λ and the damping ``B``
  (single- and multi-rate loops, computation delay; python-control).
* :mod:`.lmi` — the weights κ_i (eq. 5, 14) and common Lyapunov certificates
  as semidefinite programs (cvxpy).
* :mod:`.friction` — friction, blocking and the force dead-zone (eq. 28).
* :mod:`.contact_force` — bounds on the contact force of the combined
  vision + force law (§5.2, eq. 10, 26).
* :mod:`.robust` — worst case, robustness radius, certified cells and the
  2-D convergence domain (§4.1.1).
* :mod:`.sweeps` — chunked, resumable sweeps of the error box (NetCDF, Dask).

May import: :mod:`toolkit.native`, :mod:`toolkit.spec`, :mod:`toolkit.paper`,
:mod:`toolkit.models` and the base modules :mod:`toolkit.errors`,
:mod:`toolkit.io`, :mod:`toolkit._version`; numpy, scipy, casadi, control,
cvxpy, xarray, netCDF4, dask. Never :mod:`toolkit.study`,
:mod:`toolkit.present` or :mod:`toolkit.cli`. Results are data (arrays,
frozen dataclasses with ``as_dict()``), never text or pictures.

The package itself exports nothing (import the sub-modules), so that importing
one analysis does not load cvxpy, python-control and Dask.
"""

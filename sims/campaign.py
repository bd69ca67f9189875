"""Campaigns: many episodes, in this process or in parallel processes.

The design travels with each job (a :class:`~sims.design.SimDesign` pickles
to about 10 kB): there is no module-level state, and a design built in
memory (e.g. :meth:`~sims.design.SimDesign.with_gain`) runs the same in
workers as in this process. Episodes are independent and deterministic
given their seed, so the result does not depend on the number of workers.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed

from .design import SimDesign, load_sim_design
from .loop import EpisodeConfig, run_episode


def _init_worker() -> None:
    """Worker start-up: one BLAS/OpenMP thread per process."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _run(i: int, design: SimDesign, cfg: EpisodeConfig, keep: bool) -> tuple[int, dict]:
    """Episode ``i`` of a campaign; an exception becomes a failure outcome."""
    try:
        return i, run_episode(design, cfg, keep_traces=keep)
    except Exception as exc:  # an episode never crashes a campaign: report it
        return i, {"status": "failure", "reason": "exception", "detail": f"{type(exc).__name__}: {exc}",
                   "seed": cfg.seed, "t_fail": None, "events": []}


def run_campaign(design_path: str | None, jobs: list, workers: int = 1,
                 progress: Callable[[int, dict], None] | None = None, design: SimDesign | None = None) -> list[dict]:
    """Run ``jobs`` (``(label, cfg, keep_traces)``); results in job order.

    Parameters
    ----------
    design_path : str or None
        Design/system file (None: the shipped default); read only when
        ``design`` is not given.
    jobs : list of (str, EpisodeConfig, bool)
        From :func:`sims.scenarios.build_jobs`.
    workers : int
        Processes; 1 runs in this process.
    progress : callable(i, result), optional
        Called after each finished episode (``i``: the job's index).
    design : SimDesign, optional
        The design (sent to the workers with each job).

    Returns
    -------
    list of dict
        :func:`sims.loop.run_episode`'s results; an episode that raised is
        a failure with ``reason = "exception"``.
    """
    if design is None:
        design = load_sim_design(design_path)
    out: list[dict | None] = [None] * len(jobs)
    if workers <= 1:
        for i, (_, cfg, keep) in enumerate(jobs):
            _, r = _run(i, design, cfg, keep)
            out[i] = r
            if progress:
                progress(i, r)
        return out  # type: ignore[return-value]
    with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker) as ex:
        futs = [ex.submit(_run, i, design, cfg, keep) for i, (_, cfg, keep) in enumerate(jobs)]
        for f in as_completed(futs):
            i, r = f.result()
            out[i] = r
            if progress:
                progress(i, r)
    return out  # type: ignore[return-value]

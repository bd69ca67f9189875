"""Campaigns: many episodes in parallel processes (one design per worker).

Workers load the design file themselves (the design's CasADi objects are
not sent between processes); episodes are independent and deterministic
given their seed, so the result does not depend on the number of workers.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed

from .design import SimDesign, load_sim_design
from .loop import EpisodeConfig, run_episode

_DESIGN: SimDesign | None = None


def _init(path: str | None) -> None:
    global _DESIGN
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _DESIGN = load_sim_design(path)


def _run(args: tuple[int, EpisodeConfig, bool]) -> tuple[int, dict]:
    i, cfg, keep = args
    try:
        return i, run_episode(_DESIGN, cfg, keep_traces=keep)
    except Exception as exc:  # an episode never crashes a campaign: report it
        return i, {"status": "failure", "reason": "exception", "detail": f"{type(exc).__name__}: {exc}",
                   "seed": cfg.seed, "t_fail": None, "events": []}


def run_campaign(design_path: str | None, jobs: list, workers: int = 1,
                 progress: Callable[[int, dict], None] | None = None, design: SimDesign | None = None) -> list[dict]:
    """Run ``jobs`` (``(label, cfg, keep_traces)``); results in job order.

    Parameters
    ----------
    design_path : str or None
        Design/system file (None: the shipped default).
    workers : int
        Processes; 1 runs in this process.
    progress : callable(i, result), optional
        Called after each finished episode.
    """
    out: list[dict | None] = [None] * len(jobs)
    if workers <= 1:
        global _DESIGN
        _DESIGN = design if design is not None else load_sim_design(design_path)
        for i, (_, cfg, keep) in enumerate(jobs):
            _, r = _run((i, cfg, keep))
            out[i] = r
            if progress:
                progress(i, r)
        return out  # type: ignore[return-value]
    with ProcessPoolExecutor(max_workers=workers, initializer=_init, initargs=(design_path,)) as ex:
        futs = [ex.submit(_run, (i, cfg, keep)) for i, (_, cfg, keep) in enumerate(jobs)]
        for f in as_completed(futs):
            i, r = f.result()
            out[i] = r
            if progress:
                progress(i, r)
    return out  # type: ignore[return-value]

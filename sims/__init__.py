"""The DART PA-10 simulation of taskfn: the confirmation step of a design.

A design (or system) file is run on a simulated 7-axis Mitsubishi PA-10 with
true cameras, a wrist force/torque sensor and tight-clearance contact (see
``sims/README.md`` and ``docs/simulation.md``). The library face is
:func:`simulate` (also :func:`toolkit.simulate`); the command is
``taskfn simulate``. Modules:

* :mod:`sims.scenarios`: the four scenarios as lists of episodes, and their summaries;
* :mod:`sims.claims`: the verdict (CONFIRMED / REFUTED / UNDECIDED) on each claim a scenario tests;
* :mod:`sims.campaign`: many episodes, in parallel processes;
* :mod:`sims.loop`: one episode (world + sensors + controller at 1 kHz);
* :mod:`sims.world`, :mod:`sims.pa10`, :mod:`sims.sensors`: the truth;
* :mod:`sims.design`, :mod:`sims.controller`: what the controller knows and does;
* :mod:`sims.outputs`: metrics JSON, traces npz and figures.

``import sims`` is cheap: dartpy and the toolkit load on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Callable
    from pathlib import Path

    from .design import SimDesign

__all__ = ["simulate"]


def simulate(
    design: SimDesign | str | Path | None,
    scenario: str,
    *,
    seeds: int = 3,
    short: bool = False,
    calib_scale: float = 1.0,
    workers: int = 1,
    outdir: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    elastic_arm: bool = False,
    time_constants: float | None = None,
    envelope: dict | str | None = None,
) -> dict[str, Any]:
    """Run a simulation scenario on a design (what ``taskfn simulate`` does).

    Builds the scenario's episodes (:func:`sims.scenarios.build_jobs`), runs
    them (:func:`sims.campaign.run_campaign`), summarises them
    (:func:`sims.scenarios.summarize`), judges the design's claims
    (:func:`sims.claims.judge`, :func:`sims.claims.overall`) and, with ``outdir``, writes the
    metrics, per-episode results, traces and figures
    (:func:`sims.outputs.write_scenario`).

    Parameters
    ----------
    design : SimDesign, str, Path or None
        A loaded design (:func:`sims.design.load_sim_design`), a design or
        system TOML, or None for the shipped paper set-up.
    scenario : {"cover", "insertion", "large-error", "refute"}
        1. two-camera cover positioning (§5.1.1, Table 1); 2. tool-changer
        insertion, vision against vision + force (§5.2, Figs. 7-8);
        3. insertion from a large 6-DOF error (Fig. 9); 4. designs the
        analysis calls unstable must fail, stable ones converge.
    seeds : int
        Noise/calibration seeds per variant (≥ 1).
    short : bool
        The CI-sized version of the scenario.
    calib_scale : float
        Scale of the calibration errors drawn in the design's error box
        (≥ 0; 0: perfect calibration).
    workers : int
        Parallel processes (≥ 1); the result does not depend on it.
    outdir : str or Path, optional
        Where to write ``<scenario>_metrics.json``, ``<scenario>_episodes.json``,
        ``traces/*.npz`` and the figures (atomic writes). None: nothing written.
    progress : callable(done, total), optional
        Called with ``(0, total)`` once the episodes are built, then after
        each finished episode.
    elastic_arm : bool
        The arm's joint elasticity (harmonic drives, an ESTIMATE) in series
        with the sensor mount (:func:`sims.loop.elastic_mount`); default rigid.
    time_constants : float, optional
        Horizon of the insertion and large-error episodes in time constants ``1/(λ κ_c)`` of the design's
        vision loop (default 8 and 15, :func:`sims.scenarios.insertion_t_max`): run longer to decide the
        episodes the default leaves undecided.
    envelope : dict or "design", optional
        large-error only: draw the starts from this approach envelope (``lateral_mm``, ``height_mm``,
        ``tilt_deg``: lateral in [0, L], height in [H/2, H] above the goal, tilt in [0, T], the box of the
        analysis' region) instead of Fig. 9's ranges; ``"design"``: the envelope the design says it inserts
        from (its ``envelope_<c>`` verdict). The summary then names it (``envelope``).

    Returns
    -------
    dict
        The scenario summary, the content of ``<scenario>_metrics.json``
        (``scenario``, ``design``, ``gain``, ``variants`` → per-variant
        ``success_rate``, ``final_translation_mm``, ``peak_force_10ms_N``, …,
        plus the scenario's own tables), ``claims`` (one
        ``{"claim", "statement", "verdict", "detail", …}`` per claim tested),
        ``verdict`` (CONFIRMED, REFUTED or UNDECIDED: :func:`sims.claims.overall`),
        and ``files``: the paths written (empty without ``outdir``).

    Raises
    ------
    InputError
        Unknown scenario, ``seeds < 1``, ``workers < 1``, ``calib_scale < 0`` or a ``time_constants`` that
        is not a finite number > 0 or is given with ``short`` or for ``cover`` / ``refute``; an ``envelope``
        for another scenario than large-error, or not three numbers ≥ 0.
    ConfigError, FileNotFoundError
        The design file is invalid or missing; ``envelope="design"`` and the design states no envelope.

    Examples
    --------
    >>> import sims
    >>> sims.simulate(None, "nope")
    Traceback (most recent call last):
    ...
    toolkit.errors.InputError: unknown scenario 'nope' (expected one of: cover, insertion, large-error, refute)

    A CI-sized cover positioning (two episodes, about a minute on one core):

    >>> s = sims.simulate(None, "cover", seeds=1, short=True, outdir="sim-out")  # doctest: +SKIP
    >>> s["variants"]["D1/two"]["success_rate"]  # doctest: +SKIP
    1.0
    """
    import math
    from pathlib import Path

    from toolkit.errors import InputError

    from .scenarios import SCENARIOS

    if scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {scenario!r} (expected one of: {', '.join(SCENARIOS)})")
    if workers < 1:
        raise InputError(f"workers must be ≥ 1, got {workers}")
    if not (math.isfinite(calib_scale) and calib_scale >= 0):   # NaN compares false
        raise InputError(f"calib_scale must be a finite number ≥ 0, got {calib_scale}")

    from .campaign import run_campaign
    from .claims import judge, overall
    from .design import SimDesign, load_sim_design
    from .outputs import write_scenario
    from .scenarios import build_jobs, summarize

    d = design if isinstance(design, SimDesign) else load_sim_design(design)
    jobs = build_jobs(scenario, d, seeds, short=short, calib_scale=calib_scale, elastic_arm=elastic_arm,
                      time_constants=time_constants, envelope=envelope)
    done = 0

    def _advance(_i: int, _result: dict) -> None:
        nonlocal done
        done += 1
        progress(done, len(jobs))  # type: ignore[misc]

    if progress is not None:
        progress(0, len(jobs))
    results = run_campaign(None, jobs, workers, progress=_advance if progress is not None else None, design=d)
    summary = summarize(scenario, d, jobs, results)
    if envelope is not None:
        from .scenarios import design_envelope

        summary["envelope"] = {**(design_envelope(d) if envelope == "design" else dict(envelope)),
                               "source": "the design's envelope_<c> verdict" if envelope == "design" else "given"}
    summary["claims"] = judge(scenario, d, jobs, results, summary)
    summary["verdict"] = overall(summary["claims"])
    files = write_scenario(Path(outdir), scenario, summary, jobs, results) if outdir is not None else []
    return {**summary, "files": [str(p) for p in files]}

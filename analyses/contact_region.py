"""The analysis' insertion region against the DART simulation, on a grid of initial errors.

For a design, every start of a grid (lateral offset × height above the goal ×
tilt, the tilt with the worst sign as in
:func:`toolkit.analysis.contact_phase.initial_error`) is predicted by the
contact-phase analysis (``taskfn contact``, at the nominal calibration and μ
unless ``--worst-case``; the prediction of ``taskfn simulate``'s claim,
:func:`sims.claims.predict_episode`: the image-based approach at the run's calibration) and simulated on
the PA-10 (perfect calibration by default); the
script prints the agreement and writes ``contact_region.json`` and the region
figure with the simulated outcomes on it.

    python analyses/contact_region.py [DESIGN.toml] -o out/region [--workers 2]
        [--laterals 5,15,30] [--heights 45,85] [--tilts 0,5] [--calib-scale 0]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import toolkit
from sims.campaign import run_campaign
from sims.claims import SUPPORTS, UNDECIDED, episode_outcome, predict_episode
from sims.design import load_sim_design
from sims.loop import EpisodeConfig
from sims.scenarios import LARGE_ERROR_TIME_CONSTANTS, insertion_t_max, jam_window, sample_errors
from sims.world import PegHoleSpec
from toolkit.io import write_text_atomic
from toolkit.models import angvec2r


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",")]


def _pose(x: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(angvec2r(x[3:]), float)
    T[:3, 3] = x[:3]
    return T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("design", nargs="?", default=None)
    ap.add_argument("-o", "--output", "--outdir", dest="outdir", type=Path, default=Path("region-out"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--laterals", type=_floats, default=[5.0, 15.0, 30.0])
    ap.add_argument("--heights", type=_floats, default=[45.0, 85.0])
    ap.add_argument("--tilts", type=_floats, default=[0.0, 5.0])
    ap.add_argument("--calib-scale", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reuse", action="store_true",
                    help="re-predict the starts of OUTDIR/contact_region.json without simulating them again")
    ap.add_argument("--worst-case", action="store_true",
                    help="predict with the design's worst case (box, μ range) instead of the nominal calibration")
    a = ap.parse_args()
    d = load_sim_design(a.design)
    env = {"lateral_mm": max(a.laterals), "height_mm": max(a.heights), "tilt_deg": max(a.tilts)}
    rep = toolkit.insertion_study(d.design, envelope=env, grid=(9, 5, len(a.tilts)), worst_case=a.worst_case)
    comb = "insertion" if "insertion" in rep["pairs"] else next(iter(rep["pairs"]))
    pair = rep["pairs"][comb]
    from toolkit.analysis.contact_phase import flange_error, initial_error

    starts, jobs = [], []
    err = sample_errors(d, a.seed, a.calib_scale)
    t_max = insertion_t_max(d, comb, 300.0, LARGE_ERROR_TIME_CONSTANTS)     # the same for every start
    window = jam_window(d, comb, t_max)
    for lat in a.laterals:
        for h in a.heights:
            for t in a.tilts:
                e = err.get(pair["sensor"], {})
                fRp = PegHoleSpec(axis_tilt_deg=(e.get("normal_tilt_x_deg", 0.0), e.get("normal_tilt_y_deg", 0.0))).fRp()
                x0 = flange_error(initial_error(lat * 1e-3, h * 1e-3, np.radians(t)), fRp)
                cfg = EpisodeConfig(combination=comb, eTe0=_pose(x0), errors=err, seed=a.seed, t_max=t_max,
                                    task="insertion", jam_window_s=window)
                pred = predict_episode(d, rep, pair, cfg)      # the same prediction as taskfn simulate's claim
                starts.append({"lateral_mm": lat, "height_mm": h, "tilt_deg": t, "predicted": pred["route"],
                               "predicted_inserts": pred["inserts"]})
                jobs.append((f"l{lat:g}_h{h:g}_t{t:g}", cfg, False))
    old = a.outdir / "contact_region.json"
    if a.reuse:
        prev = {(x["lateral_mm"], x["height_mm"], x["tilt_deg"]): x for x in json.loads(old.read_text())["starts"]}
        for s in starts:
            x = prev[(s["lateral_mm"], s["height_mm"], s["tilt_deg"])]
            s.update({k: x[k] for k in ("simulated", "inserted", "decided", "reason", "peak_force_10ms_N", "t_end_s")})
        results = None
    else:
        results = run_campaign(None, jobs, a.workers, design=d)
    for s, (_, cfg, _), r in zip(starts, jobs, results or []):
        out, why = episode_outcome(r, cfg, "insertion")
        s.update({"simulated": r["reason"], "inserted": out == SUPPORTS, "decided": out != UNDECIDED,
                  "reason": why, "peak_force_10ms_N": r.get("peak_force_10ms_N"), "t_end_s": r.get("t_end")})
    dec = [s for s in starts if s["decided"]]
    agree = [s for s in dec if s["inserted"] == s["predicted_inserts"]]
    summary = {"design": d.source, "combination": comb, "calib_scale": a.calib_scale,
               "agreement": len(agree) / len(dec) if dec else None, "decided": len(dec), "starts": starts}
    a.outdir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(a.outdir / "contact_region.json", json.dumps(summary, indent=2, default=float) + "\n")
    from toolkit.present.contact_plots import region_figure

    region_figure(pair, a.outdir / "contact_region.png", simulated=[s for s in starts if s["decided"]])
    for s in starts:
        print(f"{s['lateral_mm']:5.0f} mm {s['height_mm']:4.0f} mm {s['tilt_deg']:3.0f}°  predicted "
              f"{s['predicted']:8s} simulated {s['simulated']:12s} "
              f"{'undecided' if not s['decided'] else 'agree' if s['inserted'] == s['predicted_inserts'] else 'DISAGREE'}")
    print(f"agreement: {len(agree)}/{len(dec)} decided starts"
          + (f" ({100 * len(agree) / len(dec):.0f} %)" if dec else ""))


if __name__ == "__main__":
    main()

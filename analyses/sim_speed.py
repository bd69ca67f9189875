"""Speed of the simulated insertion vs real time (target: ≥ 10× real time at 1 kHz).

Runs the combined vision + force insertion of scenario 2 (default design,
seed 1, calibration scale 0.5) in this process (one core) and prints the
real-time factor of the whole loop (physics + sensors + controller), and of
the physics step alone in the same contact state.

    python analyses/sim_speed.py [--t-max 30]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

from sims.design import load_sim_design
from sims.loop import run_episode
from sims.scenarios import build_jobs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-max", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--calib-scale", type=float, default=0.5)
    a = ap.parse_args()
    d = load_sim_design()
    jobs = build_jobs("insertion", d, a.seed + 1, calib_scale=a.calib_scale)
    out = {}
    for label in ("combined", "vision"):
        _, cfg, _ = next(j for j in jobs if j[0] == label and j[1].seed == a.seed)
        cfg = replace(cfg, t_max=a.t_max)
        t0 = time.perf_counter()
        r = run_episode(d, cfg, keep_traces=False)
        wall = time.perf_counter() - t0
        out[label] = {"sim_time_s": r["sim_time_s"], "wall_time_s": wall,
                      "realtime_factor": r["sim_time_s"] / wall, "realtime_factor_cpu": r["realtime_factor_cpu"], "status": r["status"], "reason": r["reason"],
                      "peak_force_10ms_N": r["peak_force_10ms_N"]}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

"""Markdown tables of the simulation campaigns (the numbers in docs/simulation.md).

    python analyses/sim_tables.py OUTDIR [OUTDIR ...]

Each OUTDIR is a `taskfn simulate -o OUTDIR` directory; the tables of the
scenarios found there are printed.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def f(x, nd=2):
    return "—" if x is None else f"{x:.{nd}f}"


def cover(m: dict) -> str:
    rows = ["| displacement | paper 1 cam | sim 1 cam (mean ± sd) | paper gain 2 cams | sim 2 cams (mean ± sd) | sim gain, means | sim gain, paired median (n) | 2-cam success |",
            "|---|---|---|---|---|---|---|---|"]
    for d, r in m["table1"].items():
        p = r["paper"]
        for q, unit, pk, pg in (("final_translation_mm", "mm", "translation_mm", "translation_gain_pct"),
                                ("final_rotation_deg", "°", "rotation_deg", "rotation_gain_pct")):
            v1 = m["variants"][f"{d}/one"][q]
            v2 = m["variants"][f"{d}/two"][q]
            pr = r[q]["paired_improvement_pct"]
            rows.append(f"| {d} {unit} | {p[pk]} | {f(v1['mean'])} ± {f(v1['std'])} | {p[pg]} % | {f(v2['mean'])} ± {f(v2['std'])} "
                        f"| {f(r[q]['improvement_of_means_pct'], 0)} % | {f(pr.get('median'), 0)} % ({pr['n']}) | {r['success_rate']['two'] * 100:.0f} % |")
    return "\n".join(rows)


def variants(m: dict) -> str:
    rows = ["| variant | success | failures (seed: reason @ t) | peak F 1 kHz [N] | peak F 10 ms [N] | peak τ 10 ms [N·m] | final depth / error |",
            "|---|---|---|---|---|---|---|"]
    for k, v in m["variants"].items():
        fl = "; ".join(f"{x['seed']}: {x['reason']} @ {f(x['t'], 1)} s" for x in v["failures"]) or "—"
        rows.append(f"| {k} | {v['success_rate'] * 100:.0f} % ({v['episodes']}) | {fl} | {f(v['peak_force_N']['mean'], 1)} "
                    f"| {f(v['peak_force_10ms_N']['mean'], 1)} ± {f(v['peak_force_10ms_N']['std'], 1)} | {f(v['peak_torque_10ms_Nm']['mean'], 2)} "
                    f"| {f(v['final_translation_mm']['mean'])} mm, {f(v['final_rotation_deg']['mean'], 3)}° |")
    return "\n".join(rows)


def main(dirs: list[str]) -> None:
    for d in dirs:
        for p in sorted(Path(d).glob("*_metrics.json")):
            m = json.loads(p.read_text())
            print(f"\n#### {p}\n")
            if m["scenario"] == "cover":
                print(cover(m))
            print(variants(m))
            if "force_ratio_vision_over_combined" in m:
                r = m["force_ratio_vision_over_combined"]
                print(f"\nratio vision/combined: peak F {f(r['peak_force_N'], 1)}, 10 ms F {f(r['peak_force_10ms_N'], 1)}, "
                      f"peak τ {f(r['peak_torque_Nm'], 1)}, 10 ms τ {f(r['peak_torque_10ms_Nm'], 1)}; per-seed 10 ms F median "
                      f"{f(r['per_seed_force_10ms'].get('median'), 1)} (paper ≈ 9); clearance {m.get('clearance_mm')} mm, μ {m.get('friction')}")
            if "refutation" in m:
                print("\n| variant | seed | simulation | t_fail | λmin sym(M) | min Re eig(M) | sampled-data | agree |\n|---|---|---|---|---|---|---|---|")
                for x in m["refutation"]:
                    print(f"| {x['variant']} | {x['seed']} | {x['simulation']} | {f(x['t_fail'], 1)} | {f(x['lambda_min_sym'], 3)} | "
                          f"{f(x['min_real_eig'], 3)} | {x['sampled_data_stable']} | {x['agree_eig']} |")
                pct = {k: "—" if m.get(k) is None else f"{m[k] * 100:.0f} %"
                       for k in ("agreement_rate_eig", "agreement_rate_sufficient")}
                print(f"\nagreement: {pct['agreement_rate_eig']} (eig), {pct['agreement_rate_sufficient']} (λmin sym) "
                      "of the decided episodes")


if __name__ == "__main__":
    main(sys.argv[1:])

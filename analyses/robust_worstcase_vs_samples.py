"""Worst case by NLP against the best of 10⁶ uniform random samples of the same box (default system).

Run: ``python analyses/robust_worstcase_vs_samples.py [N]`` — prints one line per
output and condition: NLP value, time, best sample, and whether the NLP is not above it.
"""

import sys
import time

from toolkit.analysis.robust.worstcase import WorstCaseProblem, sampled_minimum, worst_case
from toolkit.spec.system_file import load_system


def main(n: int = 1_000_000) -> int:
    system = load_system(None)
    conds = ("sym", "eig")
    t0 = time.perf_counter()
    brute = sampled_minimum(system, n, conditions=conds, seed=12345)
    tb = time.perf_counter() - t0
    total = {c: 0.0 for c in conds}
    ok = True
    for o in system.output_names:
        t1 = time.perf_counter()
        P = WorstCaseProblem(system, o)
        tp = time.perf_counter() - t1
        for c in conds:
            wc = worst_case(system, o, c, problem=P)
            total[c] += wc.time_s + (tp if c == "sym" else 0.0)
            b = brute[o][c]["value"]
            good = wc.value <= b + 1e-9
            ok &= good
            print(f"{o:10s} {c}: NLP {wc.value:+.6g} ({wc.time_s:.2f} s, {wc.source}, verified={wc.verified})  "
                  f"best of {n} samples {b:+.6g}  {'OK' if good else 'ABOVE'}  gap {b - wc.value:.3g}")
    print(f"NLP total: sym {total['sym']:.2f} s (incl. building the problems), eig {total['eig']:.2f} s; brute force {tb:.1f} s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000))

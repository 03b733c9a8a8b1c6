#!/usr/bin/env python3
"""Table 1 of Hess, Kempf, Schilling (2013) beside merlin's reproduction:
python3 logs/bench/table1/table.py 18      (or 100): reads logs/bench/table1/<scene>-<N>x20s.json."""
import json, math, os, sys

n = sys.argv[1] if len(sys.argv) > 1 else "18"
here = os.path.dirname(os.path.abspath(__file__))
PAPER = {  # N_fail/18, A_S, C_R, D_P, L_T, D_S (SUMMARY.md, Table 1)
    ("urban", "hand"): (7, 0.43, 0.23, 44.92, 1.57, 2.75), ("urban", "GA"): (7, 0.44, 0.15, 37.5, 2.38, 8.14),
    ("office", "hand"): (8, 0.39, 0.22, 16.92, 3.57, 2.6), ("office", "GA"): (4, 0.42, 0.13, 8.9, 5.6, 5.48),
    ("landscape", "hand"): (8, 0.42, 0.20, 75.15, 1.78, 3.62), ("landscape", "GA"): (9, 0.43, 0.30, 99.92, 2.356, 2.674),
}
f = lambda v, d=2: "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{d}f}"
print(f"| scene | set | N_fail | A_S [m] | C_R | D_P [s] | L_T | D_S median [s] | D_S, all trials [s] |")
print("|---|---|---|---|---|---|---|---|---|")
for scene in ("urban", "office", "landscape"):
    for kind in ("hand", "GA"):
        p = PAPER[(scene, kind)]
        print(f"| {scene} | paper, {kind} | {p[0]}/18 | {p[1]} | {p[2]} | {p[3]} | {p[4]} | {p[5]} | |")
    for r in json.load(open(os.path.join(here, f"{scene}-{n}x20s.json"))):
        kind = "hand (`paper`)" if r["preset"] == "paper" else f"GA (`{r['preset']}`)"
        print(f"| {scene} | merlin, {kind} | {r['n_fail']}/{r['trials']} | {f(r['a_s'])} | {f(r['c_r'])} | {f(r['d_p'])} | "
              f"{f(r['l_t'])} | {f(r['d_s_median'], 3)} | {f(r['time_all_median'], 3)} |")

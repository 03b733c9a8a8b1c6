#!/usr/bin/env python3
"""merlin's RRT* against OMPL's anytime RRT*, L_T at 1 s and 5 s of CPU, from one session's runs:
python3 logs/bench/star/compare.py logs/bench/star/rrt-star-20x5s.json logs/bench/ompl-anytime
(merlin: one 5 s run per trial, its improvements read at 1 s and 5 s; OMPL: a run per budget)."""
import json, math, statistics, sys

def med(v):
    return statistics.median(v) if v else math.nan

def fmt(v):
    return "∞" if math.isinf(v) else ("-" if math.isnan(v) else f"{v:.3f}")

merlin = json.load(open(sys.argv[1]))
ompl = {t: json.load(open(f"{sys.argv[2]}/T{t}s/results.json"))["scenes"] for t in (1, 5)}
print("| scene | budget | merlin RRT* (Dubins, forward only) solved | L_T median, solved | L_T median, all trials | OMPL RRT* (Reeds-Shepp) solved | L_T median, solved | L_T median, all trials |")
print("|---|---|---|---|---|---|---|---|")
for rec in merlin:
    scene = rec["scene"]
    for t in (1, 5):
        ours = []
        for tr in rec["per_trial"]:
            best = [p[1] for p in tr.get("progress", []) if p[0] <= t]
            ours.append(best[-1] / tr["airline"] if best else math.inf)
        theirs = [x["rel_length"] if x["success"] else math.inf
                  for x in ompl[t][scene]["planners"]["cpp-geo-RS-RRTstar"]["trials"]]
        row = [scene, f"{t} s"]
        for v in (ours, theirs):
            ok = [x for x in v if math.isfinite(x)]
            row += [f"{len(ok)}/{len(v)}", fmt(med(ok)), fmt(med(v))]
        print("| " + " | ".join(row) + " |")

#!/usr/bin/env python3
"""The README's fuzzing table from the libFuzzer logs of a run: python3 logs/fuzz/table.py logs/fuzz/long"""
import os, re, sys

d = sys.argv[1]
print("| target | what it feeds | time [s] | executions | executions/s | corpus at the end | peak RSS [MB] | crashes |")
print("|---|---|---|---|---|---|---|---|")
what = {
    "scene_json": "scene `.json` -> scene, world, robot",
    "map_yaml": "map_server `.yaml` -> grid, world (fixed image)",
    "map_image": "PGM / PNG -> grid, world (fixed YAML)",
    "movingai_map": "MovingAI `.map` -> grid, world",
    "movingai_scen": "MovingAI `.scen` -> problems, cell centres",
    "cbor_message": "CBOR -> every message type, validated, re-encoded",
}
total = 0
for t in what:
    text = open(os.path.join(d, t + ".log"), errors="replace").read()
    stat = lambda k: int(re.search(rf"stat::{k}:\s+(\d+)", text).group(1))
    ex, secs = stat("number_of_executed_units"), stat("slowest_unit_time_sec") * 0 + int(re.search(r"max_total_time=(\d+)", text).group(1)) if re.search(r"max_total_time=(\d+)", text) else None
    m = re.findall(r"#\d+\s+\w+\s+cov: \d+ ft: \d+ corp: (\d+)/", text)
    crashes = len(re.findall(r"==\d+== ERROR|panicked at|deadly signal", text))
    total += ex
    print(f"| `{t}` | {what[t]} | {secs} | {ex:,} | {ex // secs:,} | {m[-1] if m else '-'} | {stat('peak_rss_mb')} | {crashes} |")
print(f"\n{total:,} executions in all.")

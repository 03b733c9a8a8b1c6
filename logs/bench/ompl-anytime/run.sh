#!/usr/bin/env bash
# OMPL's RRT* run anytime, beside merlin's: the peer in ../shared/peer (C++, Debian libompl-dev
# 1.5.2, Reeds-Shepp state space) stops RRT* at its first solution (cost threshold infinity). This
# copies the peer, sets that threshold to 0 so RRT* keeps improving until its budget is spent,
# builds it and runs 20 trials of 1 s and of 5 s CPU per scene, seeds 1-20 (a run per budget: the
# peer records no progress). Results: T1s/ and T5s/ beside this script (results.json, results.md).
# Needs: apt-get install libompl-dev nlohmann-json3-dev; python3 with numpy.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
shared=${SHARED:-$here/../../../../shared}
work=$(mktemp -d)
mkdir -p "$work/shared"
cp -r "$shared/peer" "$shared/scenes" "$work/shared/"
cpp="$work/shared/peer/cpp/peer_bench_cpp.cpp"
# only the geometric RRTstar branch: its threshold line follows `else if (algo == "RRTstar")`
sed -i '/else if (algo == "RRTstar")/,/setPlanner/ s/ob::Cost(std::numeric_limits<double>::infinity())/ob::Cost(0.0)/' "$cpp"
grep -q 'setCostThreshold(ob::Cost(0.0))' "$cpp" || { echo "patch did not apply" >&2; exit 1; }
sh "$work/shared/peer/cpp/build.sh"
cd "$work/shared/peer"
for t in 1 5; do
    for s in office urban landscape; do
        python3 peer_bench.py --scene "../scenes/$s.json" --trials 20 --planners cpp-geo-RS-RRTstar \
            --time-limit "$t" --clock cpu --jobs 1 --out "$here/T${t}s" --cpp-bin "$work/shared/peer/cpp/build/peer_bench_cpp"
    done
done

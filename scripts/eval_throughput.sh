#!/usr/bin/env bash
# Eval throughput with 1, 2 and 4 sim + skills stacks on this machine (episodes per
# minute): for each N, start N stacks (robots w1..wN) as separate processes, run
# `sayzen eval --workers N` on the suite, stop them; then the suite serially in one
# process, and whether every episode ended the same (results, end tick, state hash)
# in all four runs. Usage:
#   scripts/eval_throughput.sh [SUITE] [SKILLS_FLAGS]   (default: the dev suite, learned skills)
set -euo pipefail
cd "$(dirname "$0")/.."
SUITE="${1:-../shared/suites/dev.jsonl}"
SKILLS_FLAGS="${2:-}"
BIN="${CARGO_TARGET_DIR:-target}/release/sayzen"
PORT=17555
EP="tcp/127.0.0.1:$PORT"
OUT="${OUT:-/tmp/sayzen-throughput}"
mkdir -p "$OUT"
for N in 1 2 4; do
  pids=()
  for k in $(seq 1 "$N"); do
    if [ "$k" = 1 ]; then
      "$BIN" sim --robot "w$k" -l "$EP" 2>"$OUT/sim-$N-$k.log" & pids+=($!)
      sleep 1
    else
      "$BIN" sim --robot "w$k" -e "$EP" -l tcp/127.0.0.1:0 2>"$OUT/sim-$N-$k.log" & pids+=($!)
    fi
    # shellcheck disable=SC2086
    "$BIN" skills --robot "w$k" $SKILLS_FLAGS -e "$EP" -l tcp/127.0.0.1:0 2>"$OUT/skills-$N-$k.log" & pids+=($!)
  done
  sleep 8
  start=$(date +%s.%N)
  "$BIN" eval --suite "$SUITE" --workers "$N" --json -e "$EP" >"$OUT/eval-$N.json" 2>"$OUT/eval-$N.log"
  end=$(date +%s.%N)
  kill -INT "${pids[@]}" 2>/dev/null || true
  wait "${pids[@]}" 2>/dev/null || true
  python3 - "$OUT/eval-$N.json" "$N" "$start" "$end" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); n = int(sys.argv[2]); secs = float(sys.argv[4]) - float(sys.argv[3])
eps = r["overall"]["episodes"]
print(f"workers {n}: {eps} episodes in {secs:.1f} s = {60*eps/secs:.1f} episodes/min; "
      f"planning {r['overall']['planning_success']:.2f}, execution {r['overall']['execution_success']:.2f}")
PY
done
# Serially, on the all-in-one stack of one process.
start=$(date +%s.%N)
# shellcheck disable=SC2086
"$BIN" eval --suite "$SUITE" $SKILLS_FLAGS --json -l tcp/127.0.0.1:$((PORT + 1)) >"$OUT/eval-0.json" 2>"$OUT/eval-0.log"
end=$(date +%s.%N)
python3 - "$OUT" "$start" "$end" <<'PY'
import json, sys
out = sys.argv[1]
runs = {n: json.load(open(f"{out}/eval-{n}.json")) for n in (0, 1, 2, 4)}
secs = float(sys.argv[3]) - float(sys.argv[2])
eps = runs[0]["overall"]["episodes"]
print(f"serial: {eps} episodes in {secs:.1f} s = {60*eps/secs:.1f} episodes/min")
row = lambda e: (e["planned"], e["planning_success"], e["execution_success"], e.get("tick"), e.get("state_hash"))
base = {e["id"]: row(e) for e in runs[0]["episodes"]}
for n in (1, 2, 4):
    diff = [e["id"] for e in runs[n]["episodes"] if row(e) != base.get(e["id"])]
    print(f"workers {n} vs serial: " + ("identical (results, end ticks, state hashes)" if not diff else "differ in " + ", ".join(diff)))
PY

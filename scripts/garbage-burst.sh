#!/usr/bin/env bash
# Does a burst of malformed messages at the full link rate slow the receivers' own frames?
# (issue 8, faults; not a CI test). Runs `fadelink demo` in pairs - without and with
# `--inject-mbps R` (garbage samples from their own participant: undeserialisable CDR and
# well-formed SparseBev with garbage codec payloads) - and prints per run the agents' mean
# frame-loop CPU and process CPU per frame, frames behind real time, neighbour frames fused and
# garbage rejected. The frame loop is what the agent owes its own frames; the garbage is paid
# for by the DDS receive threads.
#
# Usage: scripts/garbage-burst.sh [--binary PATH] [--pairs N] [--frames F] [--mbps R] [--output DIR]
set -euo pipefail

die() { echo "garbage-burst: $*" >&2; exit 1; }
bin=build/release/bench/fadelink pairs=3 frames=150 mbps=28 out=results/garbage_burst
while [[ $# -gt 0 ]]; do
  case "$1" in
    --binary) bin=$2; shift 2 ;;
    --pairs) pairs=$2; shift 2 ;;
    --frames) frames=$2; shift 2 ;;
    --mbps) mbps=$2; shift 2 ;;
    --output) out=$2; shift 2 ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) die "unknown option $1" ;;
  esac
done
[[ -x "$bin" ]] || die "$bin is not an executable (build the fadelink CLI or pass --binary)"
[[ "$pairs" =~ ^[0-9]+$ && "$pairs" -ge 1 ]] || die "--pairs must be a positive integer"
[[ "$frames" =~ ^[0-9]+$ && "$frames" -ge 10 ]] || die "--frames must be an integer >= 10"
mkdir -p "$out"

for ((i = 1; i <= pairs; ++i)); do
  for rate in 0 "$mbps"; do
    dir="$out/pair${i}_inject${rate}"
    rm -rf "$dir"
    extra=()
    [[ "$rate" != 0 ]] && extra=(--inject-mbps "$rate")
    "$bin" demo --frames "$frames" --domain $((60 + i)) --output "$dir" --images "" --no-table \
        ${extra[@]+"${extra[@]}"} >"$dir.log" 2>&1 || die "demo failed, see $dir.log"
    python3 - "$dir" "$rate" <<'PY'
import json, statistics, sys
out, rate = sys.argv[1], sys.argv[2]
report = json.load(open(out + "/report.json"))
agents = report["agents"]
mean = lambda f: statistics.mean(f(a) for a in agents)
rejected = sum(a["transport"].get("malformed_rejected", 0) + a.get("decode_rejected", 0) for a in agents)
fused = sum(n["frames_fused"] for a in agents for n in a["neighbours"].values())
inj = report.get("injector", {})
print(f"inject {rate:>5} Mbit/s: frame-loop CPU {mean(lambda a: a['timings']['busy_cpu_ms_per_frame']):.2f} ms/frame, "
      f"process CPU {mean(lambda a: a['cpu_ms_per_frame']):.2f} ms/frame, "
      f"behind {sum(a['frames_behind_real_time'] for a in agents)}, neighbour frames fused {fused}, "
      f"rejected {rejected}" + (f" (sent {inj.get('sent', 0)} to each of {len(agents)} agents, "
                                f"{inj.get('on_air_mbps', 0):.2f} Mbit/s on air)" if inj else ""))
PY
  done
done

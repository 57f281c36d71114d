#!/usr/bin/env bash
# Soak run (issue 8 item 3; not a CI test): `fadelink demo` with N connected agents at 10 Hz for
# M minutes, sampling every agent process's resident memory (VmRSS) from /proc meanwhile.
# Prints, per agent: RSS after warm-up and its least-squares slope (kB/min), frames done and
# behind real time, and per-link counts from the demo report (received, delivered, dropped by
# the link model, lost = sequence gaps, stale) with end-to-end latency percentiles; and the
# cumulative latency p50 the agents reported after the first minute and at the end.
# Not observable from outside the processes (so not reported): the DDS history sizes.
#
# Usage: scripts/soak.sh [--binary PATH] [--minutes M] [--connected N] [--output DIR]
#                        [--domain D] [--interval S] [--warmup S] [-- extra demo options...]
#        scripts/soak.sh --analyze DIR [--warmup S]   (report on a finished run again)
#   e.g. scripts/soak.sh --binary build/release/bench/fadelink -- --rsu
set -euo pipefail

die() { echo "soak: $*" >&2; exit 1; }
bin=build/release/bench/fadelink minutes=10 connected=5 out=results/soak domain=91
interval=5 warmup=60 extra=() analyze_only=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --binary) bin=$2; shift 2 ;;
    --minutes) minutes=$2; shift 2 ;;
    --connected) connected=$2; shift 2 ;;
    --output) out=$2; shift 2 ;;
    --domain) domain=$2; shift 2 ;;
    --interval) interval=$2; shift 2 ;;
    --warmup) warmup=$2; shift 2 ;;
    --analyze) out=$2; analyze_only=1; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) sed -n '2,13p' "$0"; exit 0 ;;
    *) die "unknown option $1" ;;
  esac
done
if ((analyze_only == 0)); then
[[ -x "$bin" ]] || die "$bin is not an executable (build the fadelink CLI or pass --binary)"
[[ "$minutes" =~ ^[0-9]+$ && "$minutes" -ge 1 ]] || die "--minutes must be a positive integer"
frames=$((minutes * 600))
mkdir -p "$out"
out=$(cd "$out" && pwd)

"$bin" demo --connected "$connected" --frames "$frames" --domain "$domain" --output "$out" \
    --no-table ${extra[@]+"${extra[@]}"} >"$out/demo.log" 2>&1 &
demo=$!
trap 'kill -INT $demo 2>/dev/null || true' INT TERM
echo "t_s,agent,pid,rss_kb" >"$out/rss.csv"
start=$(date +%s.%N)
while kill -0 "$demo" 2>/dev/null; do
  now=$(date +%s.%N)
  t=$(awk -v a="$start" -v b="$now" 'BEGIN { printf "%.1f", b - a }')
  for pid in $(pgrep -P "$demo" || true); do
    # An agent may exit between pgrep and these reads: tolerate it.
    id=$( (tr '\0' ' ' 2>/dev/null <"/proc/$pid/cmdline" || true) | sed -n 's/.*--id \([0-9]*\).*/\1/p')
    rss=$(awk '/^VmRSS:/ { print $2 }' "/proc/$pid/status" 2>/dev/null || true)
    [[ -n "$id" && -n "$rss" ]] && echo "$t,$id,$pid,$rss" >>"$out/rss.csv"
  done
  sleep "$interval"
done
wait "$demo" || echo "soak: demo exited with status $?" >&2
fi

/usr/bin/python3 - "$out" "$warmup" <<'EOF'
import csv, json, re, sys
out, warmup = sys.argv[1], float(sys.argv[2])
rows = [r for r in csv.DictReader(open(f"{out}/rss.csv"))]
by_agent = {}
for r in rows:
    by_agent.setdefault(int(r["agent"]), []).append((float(r["t_s"]), int(r["rss_kb"])))
print(f"Resident memory (VmRSS) per agent, sampled every few seconds; slope after {warmup:.0f} s warm-up")
print(f"{'agent':>5} {'samples':>7} {'RSS@warm MB':>11} {'RSS end MB':>10} {'slope kB/min':>12}")
for agent, pts in sorted(by_agent.items()):
    steady = [(t, r) for t, r in pts if t >= warmup]
    if len(steady) < 3:
        print(f"{agent:>5} {len(pts):>7}  (run shorter than the warm-up)")
        continue
    n = len(steady)
    mt = sum(t for t, _ in steady) / n
    mr = sum(r for _, r in steady) / n
    slope = sum((t - mt) * (r - mr) for t, r in steady) / sum((t - mt) ** 2 for t, _ in steady)
    print(f"{agent:>5} {n:>7} {steady[0][1] / 1024:>11.1f} {steady[-1][1] / 1024:>10.1f} {slope * 60:>12.1f}")

report = json.load(open(f"{out}/report.json"))
print(f"\nDemo: {report['agents_started']} agents, {report['frames']} frames at {report['rate_hz']} Hz, "
      f"wall {report['wall_time_s']:.0f} s, interrupted {report['interrupted']}, timed out {report['timed_out']}")
print(f"{'agent':>5} {'frames':>6} {'behind':>6} {'stale':>6} | per link: sender received delivered "
      f"link-dropped lost  e2e p50/p95/p99 ms")
for a in report["agents"]:
    print(f"{a['agent']:>5} {a.get('frames', 0):>6} {a.get('frames_behind_real_time', 0):>6} "
          f"{a.get('stale_dropped', 0):>6} |")
    for link in a.get("transport", {}).get("links", []):
        lat = link.get("latency", {})
        print(f"{'':>28} {link['sender']:>6} {link['received']:>8} {link['delivered']:>9} "
              f"{link['link_dropped']:>12} {link['lost']:>4}  {lat.get('p50_ms', 0):.1f}/"
              f"{lat.get('p95_ms', 0):.1f}/{lat.get('p99_ms', 0):.1f}")

# The demo's progress table (every 5 s) has each agent's cumulative latency p50: the value once
# the first minute is done against the last one.
row = re.compile(r"^\s*(\d+)\s+(vehicle|rsu)\s+(\d+)\s+[\d.]+\s+[\d.]+\s+([\d.]+)")
first, last = {}, {}
for line in open(f"{out}/demo.log", errors="replace"):
    m = row.match(line)
    if not m:
        continue
    agent, frame, p50 = int(m.group(1)), int(m.group(3)), float(m.group(4))
    if frame >= 600 and agent not in first:
        first[agent] = p50
    last[agent] = p50
if last:
    print("\nCumulative latency p50 (ms) after the first minute -> at the end:")
    for agent in sorted(last):
        print(f"  agent {agent}: {first.get(agent, float('nan')):.1f} -> {last[agent]:.1f}")
EOF
echo "soak: samples in $out/rss.csv, demo log in $out/demo.log, report in $out/report.json"

#!/usr/bin/env bash
# Soak run (issue 8 item 3; not a CI test): `fadelink demo` with 4 connected vehicles + the
# roadside unit (5 agent processes) at 10 Hz for M minutes, sampling every agent's resident
# memory (VmRSS, /proc) and the load average once a second meanwhile. By default without the
# link model (--no-link-model: every message is delivered, so every agent receives and fuses all
# four neighbours every frame for the whole run - the scene's vehicles drive out of radio range
# after the first minute, and with the DSRC model almost nothing is exchanged after that);
# --link-model keeps the model (the issue's "missed beyond the link model" then counts its
# drops out). Then it prints, and writes
# to <output>/soak_summary.json:
#  - per agent: RSS after warm-up, at the end, peak, and the least-squares slope after warm-up
#    (kB/min);
#  - per minute of frames (600 frames), over all agents: end-to-end latency p50/p95/p99 of the
#    messages fused (stamp -> delivery, from the agents' frame lines), frames behind real time,
#    the largest lag between agents, the DDS BEV reader backlog, the link model's delivery
#    queue (transport history stats) and the messages the agents hold for future frames (their
#    inbox); then first-minute vs last-minute per agent;
#  - per link (sender -> receiver): frames sent, dropped by the link model (range, fading),
#    fused, and missed beyond the link model (sent - link-dropped - fused; split into never
#    received from DDS and received but stale), with the stale causes per receiver;
#  - the DDS history bounds and peaks from the agents' summaries;
#  - checks with their thresholds (RSS slope, history growth, misses beyond the link model,
#    latency drift), each OK or FAIL.
#
# Usage: scripts/soak.sh [--binary PATH] [--minutes M | --frames F] [--connected N] [--link-model] [--output DIR]
#                        [--domain D] [--interval S] [--warmup S] [-- extra demo options...]
#        scripts/soak.sh --analyze DIR [--warmup S]   (report on a finished run again)
#   e.g. scripts/soak.sh --binary build/release/bench/fadelink            (the 10-minute soak)
#        scripts/soak.sh --link-model --domain 92 -- --range 600          (with the DSRC model, every
#                                   agent in range: the road is 500 m; fading then drops most far links)
#        scripts/soak.sh --frames 1500 --warmup 30                        (a short look)
set -euo pipefail

die() { echo "soak: $*" >&2; exit 1; }
bin=build/release/bench/fadelink minutes=10 connected=4 out=results/soak domain=91
interval=1 warmup=60 extra=() analyze_only=0 frames= link_model=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --binary) bin=$2; shift 2 ;;
    --minutes) minutes=$2; shift 2 ;;
    --frames) frames=$2; shift 2 ;;
    --connected) connected=$2; shift 2 ;;
    --output) out=$2; shift 2 ;;
    --domain) domain=$2; shift 2 ;;
    --interval) interval=$2; shift 2 ;;
    --warmup) warmup=$2; shift 2 ;;
    --analyze) out=$2; analyze_only=1; shift 2 ;;
    --link-model) link_model=1; shift ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) sed -n '2,30p' "$0"; exit 0 ;;
    *) die "unknown option $1" ;;
  esac
done
if ((analyze_only == 0)); then
[[ -x "$bin" ]] || die "$bin is not an executable (build the fadelink CLI or pass --binary)"
[[ "$minutes" =~ ^[0-9]+$ && "$minutes" -ge 1 ]] || die "--minutes must be a positive integer"
[[ -n "$frames" ]] || frames=$((minutes * 600))
[[ "$frames" =~ ^[0-9]+$ && "$frames" -ge 1 ]] || die "--frames must be a positive integer"
mkdir -p "$out"
out=$(cd "$out" && pwd)

lm=(--no-link-model)
((link_model)) && lm=()
"$bin" demo --connected "$connected" --frames "$frames" --domain "$domain" --output "$out" \
    --images "" --no-table ${lm[@]+"${lm[@]}"} ${extra[@]+"${extra[@]}"} >"$out/demo.log" 2>&1 &
demo=$!
trap 'kill -INT $demo 2>/dev/null || true' INT TERM
echo "t_s,agent,pid,rss_kb" >"$out/rss.csv"
echo "t_s,load1" >"$out/load.csv"
start=$(date +%s.%N)
echo "soak: $frames frames, sampling every ${interval}s into $out (demo pid $demo)"
while kill -0 "$demo" 2>/dev/null; do
  now=$(date +%s.%N)
  t=$(awk -v a="$start" -v b="$now" 'BEGIN { printf "%.1f", b - a }')
  echo "$t,$(cut -d' ' -f1 /proc/loadavg)" >>"$out/load.csv"
  for pid in $(pgrep -P "$demo" || true); do
    # An agent may exit between pgrep and these reads: tolerate it. The injector (if any) has
    # no --id and is skipped.
    id=$( (tr '\0' ' ' 2>/dev/null <"/proc/$pid/cmdline" || true) | sed -n 's/.* agent .*--id \([0-9]*\).*/\1/p')
    rss=$(awk '/^VmRSS:/ { print $2 }' "/proc/$pid/status" 2>/dev/null || true)
    [[ -n "$id" && -n "$rss" ]] && echo "$t,$id,$pid,$rss" >>"$out/rss.csv"
  done
  sleep "$interval"
done
wait "$demo" || echo "soak: demo exited with status $?" >&2
fi

/usr/bin/python3 - "$out" "$warmup" <<'EOF'
import csv, json, math, os, sys
out, warmup = sys.argv[1], float(sys.argv[2])
FRAMES_PER_MIN = 600
summary = {"output": out, "warmup_s": warmup}

def pct(values, q):
    """Nearest rank, as transport's Percentile."""
    if not values:
        return float("nan")
    v = sorted(values)
    return v[max(0, min(len(v) - 1, math.ceil(q * len(v)) - 1))]

def slope_per_min(pts):
    n = len(pts)
    mt = sum(t for t, _ in pts) / n
    mr = sum(r for _, r in pts) / n
    den = sum((t - mt) ** 2 for t, _ in pts)
    return 60 * sum((t - mt) * (r - mr) for t, r in pts) / den if den > 0 else 0.0

report = json.load(open(f"{out}/report.json"))
agents = {a["agent"]: a for a in report["agents"]}
rate = report["rate_hz"]
loads = [float(r["load1"]) for r in csv.DictReader(open(f"{out}/load.csv"))] if os.path.exists(f"{out}/load.csv") else []
summary["run"] = {k: report.get(k) for k in ("agents_started", "frames", "rate_hz", "wall_time_s", "interrupted",
                                             "timed_out", "faults", "policy", "ratio", "range_m", "deadline_ms")}
summary["run"]["load1_mean"] = sum(loads) / len(loads) if loads else None
summary["run"]["load1_max"] = max(loads) if loads else None
print(f"Demo: {report['agents_started']} agents, {report['frames']} frames at {rate} Hz "
      f"(real time {report['frames'] / rate:.0f} s), wall {report['wall_time_s']:.0f} s, "
      f"interrupted {report['interrupted']}, timed out {report['timed_out']}, faults {len(report['faults'])}; "
      + (f"load average mean {summary['run']['load1_mean']:.1f}, max {summary['run']['load1_max']:.1f}" if loads else "no load samples"))

# ---- memory ----------------------------------------------------------------------------------
by_pid = {}
for r in csv.DictReader(open(f"{out}/rss.csv")):
    by_pid.setdefault((int(r["agent"]), r["pid"]), []).append((float(r["t_s"]), int(r["rss_kb"])))
# The last samples of a process are its shutdown (participant deleted, maps freed): not steady state.
by_agent = {}
for (agent, pid), pts in sorted(by_pid.items(), key=lambda kv: kv[1][0][0]):
    by_agent.setdefault(agent, []).extend(pts[:-3] if len(pts) > 6 else pts)
print(f"\nResident memory (VmRSS) per agent, least-squares slope after the {warmup:.0f} s warm-up")
print(f"{'agent':>5} {'samples':>7} {'RSS@warm MB':>11} {'RSS end MB':>10} {'peak MB':>8} {'slope kB/min':>12}")
mem = {}
for agent, pts in sorted(by_agent.items()):
    steady = [(t, r) for t, r in pts if t >= warmup]
    peak = max(r for _, r in pts)
    if len(steady) < 3:
        print(f"{agent:>5} {len(pts):>7}  (run shorter than the warm-up)")
        mem[agent] = {"samples": len(pts), "peak_kb": peak, "slope_kb_per_min": None}
        continue
    s = slope_per_min(steady)
    mem[agent] = {"samples": len(steady), "rss_at_warmup_kb": steady[0][1], "rss_end_kb": steady[-1][1],
                  "peak_kb": peak, "slope_kb_per_min": s}
    print(f"{agent:>5} {len(steady):>7} {steady[0][1] / 1024:>11.1f} {steady[-1][1] / 1024:>10.1f} "
          f"{peak / 1024:>8.1f} {s:>12.1f}")
summary["memory"] = mem

# ---- per minute, from the frame lines ----------------------------------------------------------
lines = {}
for agent in agents:
    path = f"{out}/agent_{agent}.frames.jsonl"
    if os.path.exists(path):
        lines[agent] = [json.loads(l) for l in open(path) if l.strip()]
start_ns = report.get("start_ns")
minutes = {}
def bucket(m):
    return minutes.setdefault(m, {"lat": [], "lat_by_agent": {}, "behind": {}, "lag": 0, "sched_lag": 0,
                                  "bev_unread": 0, "delivery_queue": 0, "inbox": 0, "frames": 0})
for agent, ls in lines.items():
    prev_behind = 0
    for l in ls:
        b = bucket(l["frame"] // FRAMES_PER_MIN)
        b["frames"] += 1
        b["lat"] += l.get("fused_latency_ms", [])
        b["lat_by_agent"].setdefault(agent, []).extend(l.get("fused_latency_ms", []))
        b["behind"][agent] = b["behind"].get(agent, 0) + (l.get("behind", 0) - prev_behind)
        prev_behind = l.get("behind", 0)
        h = l.get("history")
        if h:
            b["bev_unread"] = max(b["bev_unread"], h.get("bev_unread_peak", h.get("bev_unread", 0)))
            b["delivery_queue"] = max(b["delivery_queue"], h.get("delivery_queue_peak", h.get("delivery_queue", 0)))
            b["inbox"] = max(b["inbox"], h.get("inbox_held", 0))
        if start_ns and "wall_ns" in l:
            b["sched_lag"] = max(b["sched_lag"], (l["wall_ns"] - start_ns) / 1e9 * rate - l["frame"])
# Lag between agents: per wall-clock second, the spread of the frames they had reached.
per_second = {}
for agent, ls in lines.items():
    for l in ls:
        if "wall_ns" in l:
            per_second.setdefault(l["wall_ns"] // 10**9, {})[agent] = l["frame"]
for sec, frames in per_second.items():
    if len(frames) > 1:
        b = bucket(min(frames.values()) // FRAMES_PER_MIN)
        b["lag"] = max(b["lag"], max(frames.values()) - min(frames.values()))
print("\nPer minute of frames (all agents): latency of fused messages (stamp -> delivery), frames behind real time,\n"
      "largest lag between agents and behind the schedule (frames), peak BEV reader backlog, delivery queue and\n"
      "messages held for future frames (inbox)")
print(f"{'min':>3} {'msgs':>6} {'p50 ms':>7} {'p95 ms':>7} {'p99 ms':>7} {'behind':>6} {'lag':>5} {'sched':>6} "
      f"{'bev unread':>10} {'deliv q':>7} {'inbox':>5}")
per_minute = []
for m in sorted(minutes):
    b = minutes[m]
    row = {"minute": m, "messages": len(b["lat"]), "p50_ms": pct(b["lat"], .5), "p95_ms": pct(b["lat"], .95),
           "p99_ms": pct(b["lat"], .99), "frames_behind": sum(b["behind"].values()), "lag_between_agents": b["lag"],
           "behind_schedule": b["sched_lag"], "bev_unread_peak": b["bev_unread"],
           "delivery_queue_peak": b["delivery_queue"], "inbox_held_max": b["inbox"]}
    per_minute.append(row)
    print(f"{m:>3} {row['messages']:>6} {row['p50_ms']:>7.1f} {row['p95_ms']:>7.1f} {row['p99_ms']:>7.1f} "
          f"{row['frames_behind']:>6} {row['lag_between_agents']:>5} {row['behind_schedule']:>6.0f} "
          f"{row['bev_unread_peak']:>10} {row['delivery_queue_peak']:>7} {row['inbox_held_max']:>5}")
summary["per_minute"] = per_minute
if len(minutes) >= 2:
    first, last = min(minutes), max(minutes)
    print(f"\nPer agent, minute {first} -> minute {last}: latency p50 / p95 / p99 ms")
    drift = {}
    for agent in sorted(lines):
        a, z = minutes[first]["lat_by_agent"].get(agent, []), minutes[last]["lat_by_agent"].get(agent, [])
        drift[agent] = {"first": [pct(a, q) for q in (.5, .95, .99)], "last": [pct(z, q) for q in (.5, .95, .99)],
                        "first_messages": len(a), "last_messages": len(z)}
        f, l = drift[agent]["first"], drift[agent]["last"]
        print(f"  agent {agent}: {f[0]:.1f} / {f[1]:.1f} / {f[2]:.1f} ({len(a)} msgs) -> "
              f"{l[0]:.1f} / {l[1]:.1f} / {l[2]:.1f} ({len(z)} msgs)")
    summary["latency_first_last_minute"] = drift

# ---- missed frames against the link model ------------------------------------------------------
print("\nPer link: frames the sender sent, dropped by the link model (range + fading), fused by the receiver,\n"
      "and missed beyond the link model = sent - link-dropped - fused (never received from DDS / stale or rejected)")
print(f"{'recv':>4} {'send':>4} {'sent':>6} {'link-drop':>9} {'fused':>6} {'beyond':>6} {'no DDS':>6} {'stale':>6} {'lost':>5}")
links_out, tot = [], {"sent": 0, "link_dropped": 0, "fused": 0, "beyond": 0}
for rid, a in sorted(agents.items()):
    for link in a.get("transport", {}).get("links", []):
        sid = link["sender"]
        if sid not in agents:
            continue  # e.g. an injector
        sent = agents[sid].get("transport", {}).get("sent", 0)
        fused = a.get("neighbours", {}).get(str(sid), {}).get("frames_fused", 0)
        beyond = sent - link["link_dropped"] - fused
        no_dds = sent - link["received"]
        row = {"receiver": rid, "sender": sid, "sent": sent, "received": link["received"],
               "link_dropped": link["link_dropped"], "delivered": link["delivered"], "fused": fused,
               "lost": link["lost"], "missed_beyond_link_model": beyond, "never_received": no_dds,
               "delivered_not_fused": link["delivered"] - fused}
        links_out.append(row)
        for k, v in (("sent", sent), ("link_dropped", link["link_dropped"]), ("fused", fused), ("beyond", beyond)):
            tot[k] += v
        print(f"{rid:>4} {sid:>4} {sent:>6} {link['link_dropped']:>9} {fused:>6} {beyond:>6} {no_dds:>6} "
              f"{link['delivered'] - fused:>6} {link['lost']:>5}")
print(f"total: sent {tot['sent']}, link-dropped {tot['link_dropped']}, fused {tot['fused']}, "
      f"missed beyond the link model {tot['beyond']} ({100 * tot['beyond'] / max(1, tot['sent']):.2f} % of sent)")
print("Stale by cause and own frames per receiver:")
for rid, a in sorted(agents.items()):
    print(f"  agent {rid}: stale {a.get('stale', {})}, rejected {a.get('transport', {}).get('malformed_rejected', 0)}, "
          f"own frames {a.get('frames', 0)}/{a.get('frames_requested', report['frames'])}, "
          f"behind real time {a.get('frames_behind_real_time', 0)}, busy {a.get('timings', {}).get('busy_ms_per_frame', 0):.1f} ms/frame, "
          f"CPU {a.get('cpu_ms_per_frame', 0):.1f} ms/frame")
summary["links"] = links_out
summary["links_total"] = tot

# ---- DDS histories -----------------------------------------------------------------------------
print("\nDDS histories at the end (agent summaries): BEV reader unread now / peak / bound, writer bound, "
      "status reader peak, delivery queue peak")
hist = {}
for rid, a in sorted(agents.items()):
    h = a.get("transport", {}).get("history")
    if not h:
        print(f"  agent {rid}: no history stats in its summary")
        continue
    hist[rid] = h
    print(f"  agent {rid}: {h['bev']['reader_unread']} / {h['bev']['reader_unread_peak']} / {h['bev']['reader_limit']}, "
          f"{h['bev']['writer_limit']}, {h['status']['reader_unread_peak']}, {h['delivery_queue_peak']}")
summary["history"] = hist

# ---- checks ------------------------------------------------------------------------------------
checks = []
def check(name, ok, detail):
    checks.append({"check": name, "ok": bool(ok), "detail": detail})
slopes = [m["slope_kb_per_min"] for m in mem.values() if m.get("slope_kb_per_min") is not None]
if slopes:
    worst = max(slopes, key=abs)
    check("RSS flat after warm-up (|slope| <= 100 kB/min every agent)", abs(worst) <= 100, f"worst {worst:.1f} kB/min")
if len(per_minute) >= 2:
    f, l = per_minute[0], per_minute[-1]
    grew = lambda a, b: b > max(1.5 * a, a + 4)
    check("no growth of DDS histories (last-minute peaks <= max(1.5 x, +4) the first minute's)",
          not grew(f["bev_unread_peak"], l["bev_unread_peak"]) and not grew(f["delivery_queue_peak"], l["delivery_queue_peak"])
          and not grew(f["inbox_held_max"], l["inbox_held_max"]),
          f"BEV unread {f['bev_unread_peak']} -> {l['bev_unread_peak']}, delivery queue {f['delivery_queue_peak']} -> "
          f"{l['delivery_queue_peak']}, inbox {f['inbox_held_max']} -> {l['inbox_held_max']}")
    if f["messages"] and l["messages"]:
        check("latency stable (last-minute p50 and p95 at most 25 % + 2 ms above the first minute's)",
              l["p50_ms"] <= 1.25 * f["p50_ms"] + 2 and l["p95_ms"] <= 1.25 * f["p95_ms"] + 2,
              f"p50 {f['p50_ms']:.1f} -> {l['p50_ms']:.1f} ms, p95 {f['p95_ms']:.1f} -> {l['p95_ms']:.1f} ms")
if tot["sent"]:
    check("no missed frames beyond the link model (<= 1 % of sent)", tot["beyond"] <= .01 * tot["sent"],
          f"{tot['beyond']} of {tot['sent']}")
own_missed = sum(a.get("frames_requested", report["frames"]) - a.get("frames", 0) for a in agents.values())
behind = sum(a.get("frames_behind_real_time", 0) for a in agents.values())
check("every agent ran all its frames", own_missed == 0, f"{own_missed} frames not run")
check("agents kept real time (frames behind <= 1 % of frames)", behind <= .01 * report["frames"] * len(agents),
      f"{behind} frames behind over {len(agents)} agents")
print("\nChecks:")
for c in checks:
    print(f"  {'OK  ' if c['ok'] else 'FAIL'} {c['check']}: {c['detail']}")
summary["checks"] = checks
with open(f"{out}/soak_summary.json", "w") as fh:
    json.dump(summary, fh, indent=2, allow_nan=True)
EOF
echo "soak: summary in $out/soak_summary.json; samples in $out/rss.csv, $out/load.csv; frame lines in" \
     "$out/agent_*.frames.jsonl; report in $out/report.json; demo log in $out/demo.log"

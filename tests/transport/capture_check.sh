#!/usr/bin/env bash
# Checks the transport's byte count against a packet capture: runs N peers (default 2) on
# loopback under tshark. Every peer is a writer and the others its readers; Fast DDS sends each
# BEV datagram (DATA / DATA_FRAG of writer entity 0x00000103) once per remote reader, the count
# models the one radio broadcast, so the IP bytes of each writer's distinct datagrams (source,
# sequence number, fragment) must equal the wire bytes the participants counted (WireModel),
# and every distinct datagram must have been captured N - 1 times.
# Usage: tests/transport/capture_check.sh <build-dir> [peers] [bytes_a] [bytes_b] [extra peer flags]
# (peers alternate bytes_a, bytes_b). Needs tshark (scripts/setup.sh installs it) and capture
# rights on lo (root); exits 77 (a skip for ctest) without them.
set -euo pipefail
build=${1:?build dir}; peers=${2:-2}; bytes_a=${3:-3001}; bytes_b=${4:-150000}
shift $(( $# < 4 ? $# : 4 )) || true
peer="$build/tests/fadelink_transport_peer"
command -v tshark >/dev/null || { echo "capture_check: tshark not installed (scripts/setup.sh)"; exit 77; }
[[ -x "$peer" ]] || { echo "capture_check: no $peer (build the tests first)"; exit 1; }
domain=$(( 100 + $$ % 120 )); base=$(( 7400 + 250 * domain ))
tmp=$(mktemp -d); echo "capture_check: tmp $tmp"
tpid=''; trap '[[ -z $tpid ]] || kill $tpid 2>/dev/null || true; [[ -n "${KEEP:-}" ]] || rm -rf "$tmp"' EXIT
# Stopped by SIGTERM a second after the last peer ends (a fixed duration cut sanitizer builds on
# a loaded machine short; tshark writes what it has, 300 s is only a bound).
tshark -i lo -a duration:300 -f "udp portrange $base-$(( base + 249 ))" \
  -w "$tmp/cap.pcap" -q 2>"$tmp/tshark.err" &
tpid=$!
# tshark needs seconds to load its dissectors: start the peers only once it captures.
for _ in $(seq 150); do grep -q "Capture started" "$tmp/tshark.err" 2>/dev/null && break; sleep 0.1; done
grep -q "Capture started" "$tmp/tshark.err" ||
  { echo "capture_check: tshark does not capture on lo:" \
      "$(grep -im1 'permission\|denied\|error' "$tmp/tshark.err" || tail -1 "$tmp/tshark.err")"; exit 77; }
sleep 0.5
pids=()
for i in $(seq "$peers"); do
  bytes=$bytes_a; (( i % 2 == 0 )) && bytes=$bytes_b
  "$peer" --id "$i" --domain $domain --agents "$peers" --frames 10 --x $(( 10 * (i - 1) )) \
    --bytes "$bytes" "$@" >"$tmp/$i.json" 2>"$tmp/$i.err" &
  pids+=($!)
done
for i in "${!pids[@]}"; do
  wait "${pids[$i]}" || { echo "capture_check: peer $(( i + 1 )) failed:"; tail -5 "$tmp/$(( i + 1 )).err"; exit 1; }
done
sleep 1; kill -TERM $tpid; wait $tpid || true
# One line per BEV datagram: source, first sequence number, first fragment, IP bytes, and
# whether it carries INFO_DST (submessage 0x0e).
tshark -r "$tmp/cap.pcap" -Y 'rtps.sm.wrEntityId == 0x00000103' -T fields -E separator='|' \
  -e rtps.guidPrefix.src -e rtps.sm.seqNumber -e rtps.data_frag.number -e ip.len -e rtps.sm.id \
  2>/dev/null > "$tmp/datagrams.txt"
read -r all distinct captured info_dst copies_ok < <(awk -F'|' -v readers=$(( peers - 1 )) '
  { split($2, seq, ","); split($3, frag, ","); key = $1 " " seq[1] " " frag[1]
    if (!(key in n)) { distinct++; bytes += $4; if ($5 ~ /(^|,)0x0e(,|$)/) dst++ }
    n[key]++; all++ }
  END { ok = 1; for (k in n) if (n[k] != readers) ok = 0
        printf "%d %d %d %d %d\n", all, distinct, bytes, dst, ok }' "$tmp/datagrams.txt")
counted=$(python3 -c 'import json,sys; print(sum(json.loads(open(f).read())["sent_wire_bytes"] for f in sys.argv[1:]))' \
  "$tmp"/[0-9]*.json)
echo "capture_check: $peers peers, payloads $bytes_a / $bytes_b B, flags '$*': $all datagrams captured," \
  "$distinct distinct ($info_dst with INFO_DST), $captured IP bytes; counted $counted"
(( copies_ok == 1 )) || { echo "capture_check: MISMATCH (a datagram was not captured once per reader)"; exit 1; }
(( distinct > 0 )) && [[ "$captured" == "$counted" ]] && echo "capture_check: OK (exact)" ||
  { echo "capture_check: MISMATCH"; exit 1; }

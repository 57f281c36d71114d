#!/usr/bin/env bash
# Checks the transport's byte count against a packet capture: runs two peers on loopback under
# tshark and compares the IP bytes of every captured BEV datagram (DATA / DATA_FRAG of the BEV
# writer, entity 0x00000103) with the wire bytes the participants counted (WireModel).
# Usage: tests/transport/capture_check.sh <build-dir> [bytes_a] [bytes_b] [extra peer flags]
# Needs tshark (scripts/setup.sh installs it) and capture rights on lo (root).
set -euo pipefail
build=${1:?build dir}; bytes_a=${2:-3001}; bytes_b=${3:-150000}; shift $(( $# < 3 ? $# : 3 )) || true
peer="$build/tests/fadelink_transport_peer"
command -v tshark >/dev/null || { echo "capture_check: tshark not installed (scripts/setup.sh)"; exit 77; }
domain=$(( 100 + $$ % 120 )); base=$(( 7400 + 250 * domain ))
tmp=$(mktemp -d); trap '[[ -n "${KEEP:-}" ]] || rm -rf "$tmp"' EXIT; echo "capture_check: tmp $tmp"
# A fixed capture duration: stopping tshark by signal lost the last packets.
tshark -i lo -a duration:20 -f "udp portrange $base-$(( base + 249 ))" -w "$tmp/cap.pcap" -q 2>"$tmp/tshark.err" &
tpid=$!
# tshark needs seconds to load its dissectors: start the peers only once it captures.
for _ in $(seq 100); do grep -q "Capture started" "$tmp/tshark.err" 2>/dev/null && break; sleep 0.1; done
sleep 0.5
"$peer" --id 1 --domain $domain --frames 10 --bytes "$bytes_a" "$@" >"$tmp/a.json" 2>"$tmp/a.err" &
apid=$!
"$peer" --id 2 --domain $domain --frames 10 --x 10 --bytes "$bytes_b" "$@" >"$tmp/b.json" 2>"$tmp/b.err"
wait $apid; wait $tpid || true
captured=$(tshark -r "$tmp/cap.pcap" -Y 'rtps.sm.wrEntityId == 0x00000103' -T fields -e ip.len 2>/dev/null |
  awk '{s += $1; n++} END {printf "%d %d", s, n}')
counted=$(python3 -c 'import json,sys; print(sum(json.loads(open(f).read())["sent_wire_bytes"] for f in sys.argv[1:]))' \
  "$tmp/a.json" "$tmp/b.json")
echo "capture_check: payloads $bytes_a / $bytes_b B, flags '$*': captured ${captured% *} IP bytes in ${captured#* } datagrams, counted $counted"
[[ "${captured% *}" == "$counted" ]] && echo "capture_check: OK (exact)" || { echo "capture_check: MISMATCH"; exit 1; }

#!/usr/bin/env bash
# Builds the codec decoder's libFuzzer harness with clang-14 (ASan + UBSan, outside the default
# gcc build) and runs it, seeded with the golden v1 messages.
# Usage: scripts/fuzz.sh [SECONDS=300] [OUT_DIR=build/fuzz]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-300}
out=${2:-build/fuzz}
mkdir -p "$out/corpus" "$out/artifacts"
clang=${CLANGXX:-clang++-14}
# vptr checks would need core's compressor typeinfo, which decoding never uses.
flags=(-std=c++20 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize=vptr -fno-sanitize-recover=undefined
       -I codec/include -I codec/src -I core/include -I /usr/include/eigen3)
# Only what decoding needs: the codec's wire, index, quantisation and decoder sources and the
# core pieces they use.
"$clang" "${flags[@]}" -o "$out/codec_decoder_fuzz" \
  tests/fuzz/codec_decoder_fuzz.cc \
  codec/src/wire_format.cc codec/src/index_coding.cc codec/src/quantize.cc codec/src/decoder.cc \
  core/src/status.cc core/src/bev_grid.cc core/src/half.cc \
  -lzstd -lxxhash
# Seeds: each golden message in both modes (as is, and re-sealed).
for f in tests/testdata/codec/*.flnk; do
  name=$(basename "$f" .flnk)
  { printf '\x00'; cat "$f"; } > "$out/corpus/${name}_raw"
  { printf '\x01'; cat "$f"; } > "$out/corpus/${name}_seal"
done
"$out/codec_decoder_fuzz" "$out/corpus" -max_total_time="$seconds" -max_len=8192 \
  -rss_limit_mb=2048 -artifact_prefix="$out/artifacts/" -print_final_stats=1

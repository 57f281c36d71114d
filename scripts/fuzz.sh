#!/usr/bin/env bash
# Builds the codec decoder's libFuzzer harness with clang-14 (ASan + UBSan, outside the default
# gcc build) and runs it, seeded with the golden v1 messages and tests/fuzz/corpus/codec/.
# Usage: scripts/fuzz.sh [SECONDS=300] [OUT_DIR=build/fuzz]
# FUZZ_TARGET=objects or FUZZ_TARGET=points fuzzes the object-list / point-cloud decoder instead
# (late / early fusion payloads), seeded with small hand-made messages (re-sealed by the harness);
# FUZZ_TARGET=pcd or FUZZ_TARGET=yaml the OPV2V dataset readers; FUZZ_TARGET=cli the command
# line's number check (bench/cli/cli_options.h).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --fuzz
seconds=${1:-300}
out=${2:-build/fuzz}
mkdir -p "$out/corpus" "$out/artifacts"
clang=${CLANGXX:-clang++-14}
# vptr checks would need core's compressor typeinfo, which decoding never uses.
flags=(-std=c++20 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize=vptr -fno-sanitize-recover=undefined
       -I codec/include -I codec/src -I core/include -I /usr/include/eigen3)
target=${FUZZ_TARGET:-codec}
# FUZZ_TARGET=pcd or FUZZ_TARGET=yaml: the OPV2V dataset readers (agents/src/dataset), seeded with
# tests/fuzz/corpus/{pcd,yaml} (ctest replays that corpus: keep what a run finds there).
if [[ $target == pcd || $target == yaml ]]; then
  corpus=$out/corpus_$target
  mkdir -p "$corpus"
  cp tests/fuzz/corpus/$target/* "$corpus/"
  extra=()
  [[ $target == yaml ]] && extra=(agents/src/dataset/yaml_lite.cc agents/src/dataset/opv2v_reader.cc)
  "$clang" "${flags[@]}" -I agents/include -o "$out/${target}_fuzz" tests/fuzz/${target}_fuzz.cc \
    agents/src/dataset/pcd.cc "${extra[@]}" core/src/status.cc
  exec "$out/${target}_fuzz" "$corpus" -max_total_time="$seconds" -max_len=16384 \
    -rss_limit_mb=2048 -artifact_prefix="$out/artifacts/" -print_final_stats=1
fi
if [[ $target == cli ]]; then
  corpus=$out/corpus_cli
  mkdir -p "$corpus"
  cp tests/fuzz/corpus/cli_number/* "$corpus/"
  "$clang" "${flags[@]}" -I bench/cli -o "$out/cli_number_fuzz" tests/fuzz/cli_number_fuzz.cc
  exec "$out/cli_number_fuzz" "$corpus" -max_total_time="$seconds" -max_len=64 \
    -rss_limit_mb=2048 -artifact_prefix="$out/artifacts/" -print_final_stats=1
fi
if [[ $target == objects || $target == points ]]; then
  src=object_list; [[ $target == points ]] && src=point_cloud
  corpus=$out/corpus_$target
  mkdir -p "$corpus"
  "$clang" "${flags[@]}" -o "$out/${src}_fuzz" tests/fuzz/${src}_fuzz.cc \
    codec/src/payload.cc codec/src/$src.cc codec/src/wire_format.cc codec/src/index_coding.cc \
    core/src/status.cc \
    core/src/bev_grid.cc -lzstd -lxxhash
  sender=$(printf '%064d' 0 | sed 's/0/\\x00/g')  # sender block after byte 8: 64 zero bytes
  if [[ $target == objects ]]; then
    printf "\x01FLOB\x01\x00\x00\x00${sender}" > "$corpus/empty"
    printf "\x01FLOB\x01\x00\x02\x00${sender}\xe8\x03\x10\x00\x60\xff\xae\x01\xb4\x00\xa0\x00\x10\x27\xc8\x01\x00\xfc\x20\x00\x60\xff\x52\x03\xf5\x00\x2c\x01\xf0\xd8\x40\x03" > "$corpus/two"
    for f in "$corpus/empty" "$corpus/two"; do head -c 8 /dev/zero >> "$f"; done
  else
    body='\x64\x00\x9c\xff\x10\x27\x05\x00\x06\x00\x07\x00'  # x[2] y[2] z[2], cm
    printf "\x01FLPC\x01\x00\x00\x00${sender}\x02\x00\x00\x00\x02\x00\x00\x00\x0c\x00\x00\x00${body}" > "$corpus/raw"
    head -c 8 /dev/zero >> "$corpus/raw"
    z=$(printf "$body" | zstd -q -c | od -An -v -tx1 | tr -d ' \n' | sed 's/../\\x&/g')
    zlen=$(printf "$z" | wc -c)
    printf "\x01FLPC\x01\x01\x00\x00${sender}\x02\x00\x00\x00\x02\x00\x00\x00$(printf '\\x%02x' "$zlen")\x00\x00\x00${z}" > "$corpus/zstd"
    head -c 8 /dev/zero >> "$corpus/zstd"
  fi
  exec "$out/${src}_fuzz" "$corpus" -max_total_time="$seconds" -max_len=8192 \
    -rss_limit_mb=2048 -artifact_prefix="$out/artifacts/" -print_final_stats=1
fi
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
# Regression seeds kept in the repository (first byte is the harness's mode): zstd bodies of
# two frames or with a skippable frame, refused since the decoder checks for exactly one frame;
# amplified_*: every cell of fp32 zeros in RLE blocks, 2 KB claiming 64 MiB (issue 19), which
# the harness's allocation count must keep within the decoder's budget.
cp tests/fuzz/corpus/codec/* "$out/corpus/"
"$out/codec_decoder_fuzz" "$out/corpus" -max_total_time="$seconds" -max_len=8192 \
  -rss_limit_mb=2048 -artifact_prefix="$out/artifacts/" -print_final_stats=1

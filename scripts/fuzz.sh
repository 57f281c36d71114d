#!/usr/bin/env bash
# Builds the codec decoder's libFuzzer harness with clang-14 (ASan + UBSan, outside the default
# gcc build) and runs it, seeded with the golden v1 messages and tests/fuzz/corpus/codec/.
# Usage: scripts/fuzz.sh [SECONDS=300] [OUT_DIR=build/fuzz]
# FUZZ_TARGET=objects or FUZZ_TARGET=points fuzzes the object-list / point-cloud decoder instead
# (late / early fusion payloads), seeded with tests/fuzz/corpus/{objects,points} (re-sealed by
# the harness); FUZZ_TARGET=pcd or FUZZ_TARGET=yaml the OPV2V dataset readers; FUZZ_TARGET=cli
# the command line's number check (bench/cli/cli_options.h).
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
  # Seeds: small hand-made messages, replayed by ctest too (tests/fuzz/CMakeLists.txt).
  cp tests/fuzz/corpus/$target/* "$corpus/"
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

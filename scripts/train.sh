#!/usr/bin/env bash
# Reproduces the shipped models (models/README.md): the simulator's training export, a
# single-agent pretraining run, then all seven variants (the single-agent one included) started
# from it with the same schedule, each one's test-split AP, and models/<variant>/ with its card. Every run is seeded and resumable: a run stopped
# part-way continues from its last epoch checkpoint when the same command is run again.
#
# Usage: scripts/train.sh [--work DIR] [--variants "single fadelead ..."] [--threads N]
#                         [--fadelink PATH] [--no-install] [--smoke]
#   --work DIR      export, runs and logs (default: build/train); needs ~7 GB for the export
#   --variants      which to train (default: all seven; the pretraining runs first when missing)
#   --threads N     torch and OpenBLAS threads (default: the machine's cores)
#   --fadelink P    the fadelink binary for the export (default: build/release/bench/fadelink,
#                   built if missing)
#   --no-install    leave models/ alone (the runs and cards stay in --work)
#   --smoke         a tiny export and a few steps per variant (CI: the loss falls, the files load)
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)

work=build/train variants="single fadelead no_cbp no_fca no_faf where2comm cosdh"
threads=$(nproc) fadelink="" install=1 smoke=0
while (($#)); do
  case "$1" in
    --work) work=$2; shift 2 ;;
    --variants) variants=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --fadelink) fadelink=$2; shift 2 ;;
    --no-install) install=0; shift ;;
    --smoke) smoke=1; install=0; shift ;;
    -h|--help) sed -n '2,16p' "$0"; exit 0 ;;
    *) echo "train.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ "$threads" =~ ^[1-9][0-9]*$ ]] || { echo "train.sh: --threads wants a positive integer, got '$threads'" >&2; exit 2; }
/usr/bin/python3 -c "import torch" 2>/dev/null ||
  { echo "train.sh: /usr/bin/python3 cannot import torch: run scripts/setup.sh --with-torch" >&2; exit 1; }
export OPENBLAS_NUM_THREADS=$threads

if [[ -z "$fadelink" ]]; then
  fadelink=build/release/bench/fadelink
  if [[ ! -x "$fadelink" ]]; then
    cmake --preset release >/dev/null
    cmake --build --preset release -j"$(nproc)" --target fadelink
  fi
fi
mkdir -p "$work"

# The export and the schedule. Full: 16 / 2 / 2 scenes of 100 frames (every 2nd of 20 s), two
# connected vehicles and the RSU; every agent is an ego in turn (4,800 training samples).
# Epochs are short (a fixed number of steps) so CBP's curriculum and the learning-rate steps
# happen inside the machine's budget (training/configs/fadelink.json, models/README.md).
if ((smoke)); then
  export_args=(--train-seeds 1 --val-seeds 17 --test-seeds 19 --frames 2 --stride 2)
  epochs=2 single_steps=3 coop_steps=3 test_samples=6 config=training/configs/smoke.json
else
  export_args=(--train-seeds 1-16 --val-seeds 17-18 --test-seeds 19-20 --frames 100 --stride 2)
  epochs=10 single_steps=600 coop_steps=60 test_samples=300 config=training/configs/fadelink.json
fi
data=$work/export
((smoke)) && rm -rf "$data" "$work/runs"  # a smoke run always starts from nothing
if [[ ! -f "$data/manifest.json" ]]; then
  rm -rf "$data"
  "$fadelink" dataset export --out "$data" --connected 2 "${export_args[@]}"
fi

# run NAME VARIANT STEPS [--init FILE]: one training run into $work/runs/NAME (resumed when a
# checkpoint is there; skipped when it has its weights).
run() {
  local out=$work/runs/$1 variant=$2 steps=$3
  shift 3
  if [[ -f "$out/model.safetensors" ]]; then echo "== $(basename "$out"): trained already"; return; fi
  echo "== $(basename "$out"): $epochs epochs of $steps steps, $threads threads"
  local resume=(); [[ -f "$out/checkpoint.pt" ]] && resume=(--resume)
  /usr/bin/python3 training/train.py --export "$data" --variant "$variant" --epochs "$epochs" \
    --max-steps "$steps" --threads "$threads" --config "$config" --out "$out" --seed 1 \
    "$@" "${resume[@]}"
}

# The single-agent pretraining every variant starts from (backbone, shrink_conv and head).
run pretrain single "$single_steps"
for v in $variants; do
  out=$work/runs/$v
  run "$v" "$v" "$coop_steps" --init "$work/runs/pretrain/model.safetensors"
  [[ -f "$out/test_ap.json" ]] && continue
  /usr/bin/python3 training/evaluate.py --export "$data" --model "$out/model.safetensors" \
    --split test --threads "$threads" --max-samples "$test_samples" \
    --out "$out/test_ap.json.partial" >/dev/null
  mv "$out/test_ap.json.partial" "$out/test_ap.json"
  if ((smoke)); then  # the same validation samples every epoch: their loss must fall
    /usr/bin/python3 - "$out/log.jsonl" <<'PY'
import json, sys
losses = [r["val_loss"] for r in map(json.loads, open(sys.argv[1])) if r["type"] == "epoch"]
if not losses[-1] < losses[0]:
    sys.exit(f"train.sh: {sys.argv[1]}: validation loss did not fall: {losses}")
print(f"validation loss {losses[0]:.4f} -> {losses[-1]:.4f}")
PY
  fi
done

if ((install)); then
  /usr/bin/python3 training/model_cards.py --runs "$work/runs" --models "$repo/models" --export "$data"
fi
echo "train.sh: runs in $work/runs"

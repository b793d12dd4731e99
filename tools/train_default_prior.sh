#!/usr/bin/env bash
# Reproduce the shipped human pre-grasp prior (src/synmandex/human/prior/data/human_prior_default.pt)
# and the held-out sets benchmarks/bench_prior.py measures it on. Usage:
#   tools/train_default_prior.sh [WORK_DIR] [CHECKPOINT]
# Steps: the 312-object manifest (seed 0); split by instance (per class the first 2 instances
# train, the last one is held out); synthesise 100 grasps per object (training set; held-out
# references with seed 0 and a second held-out draw with seed 1, the synthesiser-vs-itself
# baseline); train the prior on the CPU (3000 AdamW steps, seed 0).
set -euo pipefail
WORK=${1:-prior_work}
CKPT=${2:-src/synmandex/human/prior/data/human_prior_default.pt}
BIN=${BIN:-.venv/bin}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
mkdir -p "$WORK"
"$BIN/synmandex" objects manifest --instances 312 --seed 0 --out "$WORK/manifest312.json"
"$BIN/synmandex" prior split --manifest "$WORK/manifest312.json" --out-dir "$WORK" \
  --train-per-class 2 --heldout-per-class 1
"$BIN/synmandex" human synthesize --manifest "$WORK/train.json" --per-object 100 --out "$WORK/train" --workers 2
"$BIN/synmandex" human synthesize --manifest "$WORK/heldout.json" --per-object 100 --out "$WORK/heldout" --workers 2
"$BIN/synmandex" human synthesize --manifest "$WORK/heldout.json" --per-object 100 --seed 1 \
  --out "$WORK/heldout_seed1" --workers 2
"$BIN/synmandex" prior train --data "$WORK/train" --out "$CKPT" --seed 0 --steps 3000 --batch-size 256 \
  --hidden 256 --blocks 3 --point-dims 32,64,128 --points 256 --overwrite --json | tee "$WORK/train_report.json"

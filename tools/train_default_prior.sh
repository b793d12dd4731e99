#!/usr/bin/env bash
# Reproduce the human pre-grasp prior and the held-out sets benchmarks/bench_prior.py measures it
# on. Usage:
#   tools/train_default_prior.sh [WORK_DIR] [CHECKPOINT]
# Steps: the 312-object manifest (seed 0); split by instance (per class the first 11 instances
# train, the last one is held out: 275 training objects, 25 held out; the 12th instance of the
# 13-instance classes is unused); synthesise 40 grasps per training object and 100 per held-out
# object (references with seed 0, a second draw with seed 1 for the synthesiser-vs-itself
# baseline); train the prior on the CPU (4800 AdamW steps of 128, seed 0). Single-threaded
# (OMP_NUM_THREADS=1) and one synthesis worker by default (WORKERS=N to change: the files do not
# depend on it).
set -euo pipefail
WORK=${1:-prior_work}
CKPT=${2:-src/synmandex/human/prior/data/human_prior_default.pt}
BIN=${BIN:-.venv/bin}
WORKERS=${WORKERS:-1}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
mkdir -p "$WORK"
"$BIN/synmandex" objects manifest --instances 312 --seed 0 --out "$WORK/manifest312.json"
"$BIN/synmandex" prior split --manifest "$WORK/manifest312.json" --out-dir "$WORK" \
  --train-per-class 11 --heldout-per-class 1
"$BIN/synmandex" human synthesize --manifest "$WORK/heldout.json" --per-object 100 --out "$WORK/heldout" \
  --workers "$WORKERS"
"$BIN/synmandex" human synthesize --manifest "$WORK/train.json" --per-object 40 --out "$WORK/train" \
  --workers "$WORKERS"
"$BIN/synmandex" human synthesize --manifest "$WORK/heldout.json" --per-object 100 --seed 1 \
  --out "$WORK/heldout_seed1" --workers "$WORKERS"
"$BIN/synmandex" prior train --data "$WORK/train" --out "$CKPT" --seed 0 --steps 4800 --batch-size 128 \
  --hidden 256 --blocks 3 --point-dims 32,64,128 --points 256 --overwrite --json | tee "$WORK/train_report.json"

#!/usr/bin/env bash
# The two-stage protocol of docs/training.md on the real data, as run for the numbers in this
# folder (a 2-core CPU, one training process at a time): build PP-R2R (radius mean), pretrain
# the baseline on R2R, fine-tune the four variants from that checkpoint for the same number of
# iterations with seeds 0, 1, 2, then aggregate. Run from the repository root with the
# virtual environment active; DATA is the folder with connectivity/ and R2R/, RUNS where the
# run directories go (not the repository). Safe to run again after a stop: every train
# command carries --resume, so finished runs are kept and a stopped one goes on from its
# checkpoint.
set -euo pipefail
DATA=${DATA:-../shared/data}
RUNS=${RUNS:-runs}
PRETRAIN=${PRETRAIN:-3000}
FINETUNE=${FINETUNE:-400}
NICE=${NICE:-nice -n 10}
OUT=docs/results/training-cpu
INPUTS=(--data out/pp_r2r_radius-mean/1.0.0 --r2r "$DATA/R2R" --connectivity "$DATA/connectivity"
        --threads 1)

[ -f out/pp_r2r_radius-mean/1.0.0/manifest.json ] ||
  pp-r2r build --connectivity "$DATA/connectivity" \
    "$DATA"/R2R/R2R_{train,val_seen,val_unseen}.json --radius mean --name pp_r2r_radius-mean \
    --out out

# Stage 1: the baseline on R2R from random weights.
$NICE pp-r2r train --variant baseline --iters "$PRETRAIN" --seed 0 --out "$RUNS/pretrain" \
  "${INPUTS[@]}" --resume

# Stage 2: every variant from that checkpoint (weights and Adam state), the same iterations,
# three seeds; a validation on 100 paths per split every FINETUNE/4 iterations for the figure.
for variant in baseline proper progressive non-progressive; do
  $NICE pp-r2r train --variant "$variant" --iters "$FINETUNE" --seeds 0,1,2 \
    --init "$RUNS/pretrain" --init-optimizer --eval-every $((FINETUNE / 4)) --eval-paths 100 \
    --out "$RUNS/finetune/{variant}-seed{seed}" "${INPUTS[@]}" --resume
done

# One more configuration of proper: L_f and L_p at a tenth of the paper's weight.
$NICE pp-r2r train --variant proper --lambda-f 0.1 --lambda-p 0.1 --iters "$FINETUNE" \
  --seeds 0,1,2 --init "$RUNS/pretrain" --init-optimizer --eval-every $((FINETUNE / 4)) \
  --eval-paths 100 --out "$RUNS/finetune/{variant}-lambda0.1-seed{seed}" "${INPUTS[@]}" --resume

# The aggregate (what docs/training.md quotes) and the figure.
pp-r2r train-report "$RUNS"/finetune/* > "$OUT/report.md"
pp-r2r train-report "$RUNS"/finetune/* --format json > "$OUT/report.json"
pp-r2r train-report "$RUNS"/finetune/* --table seeds --plot "$OUT/spl-share.svg" > /dev/null
pp-r2r train-report "$RUNS/pretrain" --table 4 > "$OUT/pretrain.md"

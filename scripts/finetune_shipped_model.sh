#!/usr/bin/env bash
# Version 2.1 of sganvo_ros/models/sganvo_lite.pt: version 2 (the model of commit 20ddc0e)
# fine-tuned with `sganvo-train --init` on all the drives of config/shipped_drives.yaml,
# the sharp-turn and stop-and-go ones included, at half the learning rate and four times
# the depth distillation weight. The rest is scripts/train_shipped_model.sh: it renders
# what is missing, trains (re-running continues), exports best.pt and scores the test drives.
#
#   scripts/finetune_shipped_model.sh [extra sganvo-train flags, e.g. --time-limit 60]
#
# Environment: INIT (the version 2 weights; taken from git when absent), RUN, and those of
# train_shipped_model.sh.
set -euo pipefail
cd "$(dirname "$0")/.."

INIT=${INIT:-runs/sganvo_lite_v2.pt} INIT_COMMIT=${INIT_COMMIT:-20ddc0e} \
    RUN=${RUN:-runs/sganvo_lite_ft} \
    exec scripts/train_shipped_model.sh \
    --set optim.lr=1e-4 --set optim.critic_lr=1e-4 --set optim.max_iterations=800 \
    --set optim.lr_decay_fraction=0.5 --set losses.depth_distillation_weight=2.0 "$@"

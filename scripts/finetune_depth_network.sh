#!/usr/bin/env bash
# Version 2.2 of sganvo_ros/models/sganvo_lite.pt: version 2.1 (the model of commit 3fbf083)
# with its depth network fine-tuned alone. Every other part of the generator keeps its
# weights (optim.frozen), so the motion stays version 2.1's; the depth network trains on
# all the drives of config/shipped_drives.yaml with a stronger distillation from the stereo
# matcher, and best.pt is the lowest depth Abs Rel of the network alone on the validation
# drives. The rest is scripts/train_shipped_model.sh: it renders what is missing, trains
# (re-running continues), exports best.pt and scores the test drives.
#
#   scripts/finetune_depth_network.sh [extra sganvo-train flags, e.g. --time-limit 60]
#
# Environment: INIT (the version 2.1 weights; taken from git when absent), RUN, and those of
# train_shipped_model.sh.
set -euo pipefail
cd "$(dirname "$0")/.."

INIT=${INIT:-runs/sganvo_lite_v2_1.pt} INIT_COMMIT=${INIT_COMMIT:-3fbf083} \
    VALIDATION=${VALIDATION:-09 v09b v03 v04} RUN=${RUN:-runs/sganvo_lite_depth} \
    exec scripts/train_shipped_model.sh \
    --set 'optim.frozen=[cells, a_units, a_hat_units, pose_net]' \
    --set optim.lr=2e-4 --set optim.critic_lr=1e-4 --set optim.max_iterations=1400 \
    --set optim.lr_decay_fraction=0.5 --set losses.depth_distillation_weight=8.0 \
    --set losses.pose_distillation_weight=0.0 --set validation.every_iterations=100 \
    --set validation.max_frames=200 --set validation.best_metric=network/abs_rel \
    --set validation.odometer.refine_iterations=0 --set checkpoint.interval=100 "$@"

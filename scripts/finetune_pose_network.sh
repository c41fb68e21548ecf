#!/usr/bin/env bash
# Version 2.3 of sganvo_ros/models/sganvo_lite.pt: version 2.2 (the model of commit 05a892c)
# with its pose network fine-tuned alone on windows played forward and backward. Version
# 2.2's PoseNet read its turns from how the scene looks, not from how the two images differ
# (a pair played backwards gave the same turn: docs/model.md, "The appearance shortcut").
# Time reversal (data.augment.reverse_probability) makes that guess wrong in half the
# windows; the pose distillation from the refined motions, five times version 2's, gives
# each window its answer. Every other part keeps its weights (optim.frozen), so the depth
# network stays version 2.2's. best.pt is the lowest t_rel of the network alone on the
# validation drives, which also report whether it reads the motion (reversal_every). The
# shipped run stopped at iteration 962 for time (best.pt: 800); add --stop-at 962 for the
# same budget. The rest is scripts/train_shipped_model.sh: it renders what is missing,
# trains (re-running continues), exports best.pt and scores the test drives.
#
#   scripts/finetune_pose_network.sh [extra sganvo-train flags, e.g. --stop-at 962]
#
# Environment: INIT (the version 2.2 weights; taken from git when absent), RUN, and those of
# train_shipped_model.sh.
set -euo pipefail
cd "$(dirname "$0")/.."

INIT=${INIT:-runs/sganvo_lite_v2_2.pt} INIT_COMMIT=${INIT_COMMIT:-05a892c} \
    VALIDATION=${VALIDATION:-09 v09b v03 v04} RUN=${RUN:-runs/sganvo_lite_pose} \
    exec scripts/train_shipped_model.sh \
    --set 'optim.frozen=[cells, a_units, a_hat_units, depth_net]' \
    --set data.augment.reverse_probability=0.5 \
    --set optim.lr=2e-4 --set optim.critic_lr=1e-4 --set optim.max_iterations=1500 \
    --set optim.lr_decay_fraction=0.5 --set losses.pose_distillation_weight=0.5 \
    --set validation.every_iterations=100 --set validation.max_frames=200 \
    --set validation.odometer.refine_iterations=0 --set validation.reversal_every=5 \
    --set checkpoint.interval=100 "$@"

#!/usr/bin/env bash
# sganvo_ros/models/sganvo_robot.pt: the shipped KITTI-shaped model (sganvo_lite.pt 2.3, the
# model of commit de1fefc) fine-tuned on drives filmed through low, narrow robot stereo
# cameras (config/robot_drives.yaml: ZED-, RealSense D435- and OAK-D-like rigs, each at its
# own image size, cropped to the network's shape as the odometer crops them). Through such
# a camera the KITTI-shaped network's depth comes out short by a factor of two to four, and
# its motion with it. The depth and pose networks train; the recurrent layers keep their
# weights (optim.frozen), which also keeps the step cheaper. The depth network leans on the
# stereo matcher's disparities through the rig's own baseline (depth distillation, as
# version 2.2's recipe), the pose network on the refined motions and on windows played
# backwards (as version 2.3's). best.pt is the lowest pooled t_rel of the network alone on
# the three validation drives. The rest is scripts/train_shipped_model.sh: it renders what
# is missing, trains (re-running continues) and exports best.pt.
#
#   scripts/finetune_robot_model.sh [extra sganvo-train flags, e.g. --time-limit 60]
#
# Environment: INIT (the sganvo_lite.pt 2.3 weights; taken from git when absent), RUN, and
# those of train_shipped_model.sh.
set -euo pipefail
cd "$(dirname "$0")/.."

DRIVES=config/robot_drives.yaml MODEL=sganvo_ros/models/sganvo_robot.pt \
    INIT=${INIT:-runs/sganvo_lite_v2_3.pt} INIT_COMMIT=${INIT_COMMIT:-de1fefc} \
    INIT_MODEL=sganvo_ros/models/sganvo_lite.pt DATA=${DATA:-runs/robot_data} \
    VALIDATION=${VALIDATION:-zv0 dv0 ov0} RUN=${RUN:-runs/sganvo_robot} \
    exec scripts/train_shipped_model.sh \
    --set 'optim.frozen=[cells, a_units, a_hat_units]' \
    --set data.augment.reverse_probability=0.5 \
    --set optim.lr=2e-4 --set optim.critic_lr=1e-4 --set optim.max_iterations=800 \
    --set optim.lr_decay_fraction=0.5 --set losses.depth_distillation_weight=8.0 \
    --set losses.pose_distillation_weight=0.5 --set validation.every_iterations=100 \
    --set validation.max_frames=150 --set validation.odometer.refine_iterations=0 \
    --set validation.reversal_every=5 --set checkpoint.interval=50 "$@"

#!/usr/bin/env bash
# Reproduce sganvo_ros/models/sganvo_lite.pt: render the synthetic drives, bag them, train the
# lite network (config/train_lite.yaml), export best.pt and score it on a held-out drive.
#
#   scripts/train_shipped_model.sh [extra sganvo-train flags, e.g. --time-limit 60]
#
# Re-running continues: drives already rendered are kept, training resumes from
# $RUN/last.pt. Environment: PY (python), POSES (the real KITTI trajectories),
# DATA (rendered drives and bags), RUN (the training run), FRAMES (frames per drive).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PY:-.venv/bin/python}
POSES=${POSES:-../shared/data/kitti_odometry_gt_poses}
DATA=${DATA:-runs/shipped_data}
RUN=${RUN:-runs/sganvo_lite}
FRAMES=${FRAMES:-300}
MODEL=sganvo_ros/models/sganvo_lite.pt

# sequence:seed. Each drive follows the first $FRAMES poses of that real KITTI trajectory
# through a world built from its own seed: training, validation (best.pt) and the model card's
# held-out drive never share a seed.
TRAIN_DRIVES="00:100 02:102 05:105 06:106 08:108"
VAL_DRIVE="09:109"
TEST_DRIVE="10:110"

render() {  # render SEQ SEED: KITTI folder and bag of one drive, unless already there
    local seq=$1 seed=$2
    if [ ! -f "$DATA/kitti/poses/$seq.txt" ]; then
        rm -rf "$DATA/kitti/sequences/$seq"
        "$PY" -m sganvo_ros.data.synth --out "$DATA/kitti" --sequence "$seq" \
            --frames "$FRAMES" --size 416x128 --seed "$seed" --trajectory "$POSES/$seq.txt"
    fi
    if [ ! -f "$DATA/bags/$seq/metadata.yaml" ]; then
        rm -rf "$DATA/bags/$seq"
        "$PY" -m sganvo_ros.data.kitti2bag "$DATA/kitti" --sequence "$seq" --out "$DATA/bags/$seq"
    fi
}

bags=()
for drive in $TRAIN_DRIVES; do
    render "${drive%%:*}" "${drive##*:}"
    bags+=("$DATA/bags/${drive%%:*}")
done
render "${VAL_DRIVE%%:*}" "${VAL_DRIVE##*:}"
render "${TEST_DRIVE%%:*}" "${TEST_DRIVE##*:}"

resume=()
[ -f "$RUN/last.pt" ] && resume=(--resume)
status=0
"$PY" -m sganvo_ros.train --config config/train_lite.yaml --out "$RUN" \
    --bags "${bags[@]}" \
    --val-kitti "$DATA/kitti:${VAL_DRIVE%%:*}" \
    "${resume[@]}" "$@" || status=$?
if [ "$status" -eq 3 ]; then  # --stop-at / --time-limit: ship the best so far
    echo "training stopped early; run this script again to continue it" >&2
elif [ "$status" -ne 0 ]; then
    echo "training stopped (exit $status); run this script again to continue" >&2
    exit "$status"
fi

"$PY" -c "import sys; from sganvo_ros.train.checkpointing import export_model; \
export_model(sys.argv[1], sys.argv[2])" "$RUN/best.pt" "$MODEL"
test_seq=${TEST_DRIVE%%:*}
# The model card's three rows: the node's default (stereo depth fusion and photometric motion
# refinement), the network's own depth with the refinement (a monocular camera), and the
# network alone.
score() {  # score NAME [sganvo-eval run flags]
    local out="$RUN/eval_${test_seq}$1"
    shift
    "$PY" -m sganvo_ros.evaluate.cli run --checkpoint "$MODEL" --bag "$DATA/kitti" \
        --sequence "$test_seq" --out "$out" "$@"
    "$PY" -m sganvo_ros.evaluate.cli snippets --gt "$out/gt.txt" \
        --result "$out/trajectory.txt" --json "$out/snippets.json"
}
score ""
score _network_depth --no-stereo-depth
score _network --no-stereo-depth --refine-iterations 0
ls -l "$MODEL"

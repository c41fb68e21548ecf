#!/usr/bin/env bash
# Reproduce sganvo_ros/models/sganvo_lite.pt: render the synthetic drives of
# config/shipped_drives.yaml, bag them, train the lite network (config/train_lite.yaml),
# export best.pt and score it on the held-out test drives, the network alone beside the
# odometer.
#
#   scripts/train_shipped_model.sh [extra sganvo-train flags, e.g. --time-limit 60]
#
# Re-running continues: drives already rendered are kept, training resumes from
# $RUN/last.pt. Environment: PY (python), POSES (the real KITTI trajectories), DATA
# (rendered drives and bags), RUN (the training run), JOBS (drives rendered at once),
# CONFIG (the training recipe), VALIDATION (the validation drives scored during training:
# "09", as for versions 2 and 2.1, by default), DRIVES (the drive list), MODEL (where
# best.pt is exported), and for a fine-tune INIT (the weights to start from), INIT_COMMIT
# (the commit whose model INIT is, taken from git when INIT is absent) and INIT_MODEL (that
# model's path in the commit: MODEL by default).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PY:-.venv/bin/python}
POSES=${POSES:-../shared/data/kitti_odometry_gt_poses}
DATA=${DATA:-runs/shipped_data}
RUN=${RUN:-runs/sganvo_lite}
JOBS=${JOBS:-2}
CONFIG=${CONFIG:-config/train_lite.yaml}
VALIDATION=${VALIDATION:-09}
DRIVES=${DRIVES:-config/shipped_drives.yaml}
MODEL=${MODEL:-sganvo_ros/models/sganvo_lite.pt}
init=()
if [ -n "${INIT:-}" ]; then
    if [ ! -f "$INIT" ]; then
        mkdir -p "$(dirname "$INIT")"
        git show "$INIT_COMMIT:${INIT_MODEL:-$MODEL}" > "$INIT"
    fi
    init=(--init "$INIT")
fi

"$PY" scripts/render_drives.py --drives "$DRIVES" --out "$DATA" --poses "$POSES" --jobs "$JOBS"
names() {  # names GROUP: the drives of one group of the drive list
    "$PY" -c "import sys, yaml; print(' '.join(str(d['name']) for d in \
yaml.safe_load(open(sys.argv[1]))[sys.argv[2]]))" "$DRIVES" "$1"
}
bags=()
for name in $(names train); do bags+=("$DATA/bags/$name"); done
validation=()
for name in $VALIDATION; do validation+=("$DATA/kitti:$name"); done

resume=()
[ -f "$RUN/last.pt" ] && resume=(--resume)
status=0
"$PY" -m sganvo_ros.train --config "$CONFIG" --out "$RUN" \
    --bags "${bags[@]}" --val-kitti "${validation[@]}" "${init[@]}" "${resume[@]}" "$@" || status=$?
if [ "$status" -eq 3 ]; then  # --stop-at / --time-limit: ship the best so far
    echo "training stopped early; run this script again to continue it" >&2
elif [ "$status" -ne 0 ]; then
    echo "training stopped (exit $status); run this script again to continue" >&2
    exit "$status"
fi

"$PY" -c "import sys; from sganvo_ros.train.checkpointing import export_model; \
export_model(sys.argv[1], sys.argv[2])" "$RUN/best.pt" "$MODEL"
# The model card's three rows on every test drive: the node's default (stereo depth fusion
# and motion refinement) and, in the same pass, the network alone; then the network's own
# depth with the refinement (a monocular camera).
for name in $(names test); do
    for mode in default monocular; do
        out="$RUN/eval_${name}_$mode"
        flags=()
        [ "$mode" = monocular ] && flags=(--no-stereo-depth)
        "$PY" -m sganvo_ros.evaluate.cli run --checkpoint "$MODEL" --bag "$DATA/kitti" \
            --sequence "$name" --out "$out" "${flags[@]}"
        "$PY" -m sganvo_ros.evaluate.cli snippets --gt "$out/gt.txt" \
            --result "$out/trajectory.txt" --json "$out/snippets.json"
    done
    "$PY" -m sganvo_ros.evaluate.cli snippets --gt "$out/gt.txt" \
        --result "$out/trajectory_network.txt" --json "$out/snippets_network.json"
done
"$PY" bench/network_health.py --checkpoint "$MODEL"
ls -l "$MODEL"

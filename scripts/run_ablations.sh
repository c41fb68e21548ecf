#!/usr/bin/env bash
# Table V's ablations on one CPU budget: the shipped recipe (config/train_lite.yaml, L = 2,
# N = 3, detached layer targets) with one thing changed, then scored as the network alone:
# the validation figures where each run stopped (scalars.csv) and bench/network_health.py
# on the held-out drive along KITTI 10. Each run sees the same number of frames: a window
# of N frames (and the one before it) stops at ITER * 4 / (N + 1), so N = 5 at 2/3 of ITER.
#
#   scripts/run_ablations.sh ITER RUN...
#   scripts/run_ablations.sh 300 L2_N3 L1_N3 L2_N5         # the number of layers, the window
#   OUT=runs/ablation_200 scripts/run_ablations.sh 200 L2_N3 L2_N3_free_targets
#
# L2_N3 is the reference, the recipe unchanged; a copy of the shipped run's folder stopped
# at ITER serves as well. Needs the drives of scripts/train_shipped_model.sh (DATA).
# Environment: PY, DATA, OUT (default runs/ablation), THREADS (CPU threads a run, default 1).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PY:-.venv/bin/python}
DATA=${DATA:-runs/shipped_data}
OUT=${OUT:-runs/ablation}
THREADS=${THREADS:-1}
ITER=$1
shift
RUNS=("$@")

declare -A CHANGE=(
    [L2_N3]=""
    [L1_N3]="--set model.overrides.num_layers=1"
    [L2_N5]="--set model.overrides.window=5"
    [L2_N3_free_targets]="--set losses.detach_layer_targets=false"
)
declare -A WINDOW=([L2_N3]=3 [L1_N3]=3 [L2_N5]=5 [L2_N3_free_targets]=3)

bags=()
for name in $("$PY" -c "import sys, yaml; print(' '.join(str(d['name']) for d in \
yaml.safe_load(open(sys.argv[1]))['train']))" config/shipped_drives.yaml); do
    bags+=("$DATA/bags/$name")
done

stops=()
for name in "${RUNS[@]}"; do
    [ -n "${WINDOW[$name]+set}" ] || { echo "unknown run $name" >&2; exit 2; }
    window=${WINDOW[$name]}
    stop=$((ITER * 4 / (window + 1)))
    stops+=("$stop")
    run="$OUT/$name"
    resume=()
    [ -f "$run/last.pt" ] && resume=(--resume)
    # shellcheck disable=SC2086  # CHANGE holds flags
    "$PY" -m sganvo_ros.train --config config/train_lite.yaml --out "$run" \
        --bags "${bags[@]}" --val-kitti "$DATA/kitti:09" --stop-at "$stop" \
        --set "cpu_threads=$THREADS" --set logging.progress_bar=false \
        --set "validation.every_iterations=$stop" ${CHANGE[$name]} "${resume[@]}" \
        || [ $? -eq 3 ]
done

"$PY" - "$OUT" "${#RUNS[@]}" "${RUNS[@]}" "${stops[@]}" <<'PYEOF'
import csv
import sys

out, count = sys.argv[1], int(sys.argv[2])
runs, stops = sys.argv[3 : 3 + count], sys.argv[3 + count :]
tags = ["t_rel", "r_rel", "yaw_corr", "speed_err", "abs_rel"]
print("validation (KITTI 09, seed 109, 200 frames), the network alone")
print("| run | iteration | " + " | ".join(tags) + " |\n" + "|---" * (len(tags) + 2) + "|")
for run, step in zip(runs, stops):
    with open(f"{out}/{run}/scalars.csv") as f:
        rows = {r["tag"]: float(r["value"]) for r in csv.DictReader(f) if r["step"] == step}
    cells = " | ".join(f"{rows[f'val/network/{t}']:.3f}" for t in tags)
    print(f"| {run} | {step} | {cells} |")
PYEOF
checkpoints=()
for name in "${RUNS[@]}"; do checkpoints+=("$OUT/$name/last.pt"); done
"$PY" bench/network_health.py --checkpoint "${checkpoints[@]}"

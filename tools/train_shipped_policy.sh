#!/usr/bin/env bash
# Rebuild the shipped 3D-CNN (assets/policies/cnn3d_dagger.pt) from nothing, with
# this project's own commands: the demo's collection, behavioural cloning, then
# four DAgger rounds, each followed by fine-tuning on the aggregate. About 45 min
# on a 2-core CPU. CPU training is deterministic under the seed, so on the same
# torch build this is expected to give the same network (see
# assets/policies/README.md for how the shipped file was made). Every step
# resumes: run it again after an interruption.
#
#   tools/train_shipped_policy.sh [WORK_DIR]      (default runs/shipped)
#
# PLAN=no_recovery tools/train_shipped_policy.sh runs/norec runs the same pipeline
# without the recovery sessions: the ablation in the README's closed-loop section.
set -euo pipefail
W=${1:-runs/shipped}
RC=${RC:-rc-testbed}
PLAN=${PLAN:-paper}
DS=$W/dataset

$RC collect --out "$DS" --plan "$PLAN" --episodes 80 --episode-seconds 20 --workers 2 --no-progress
$RC train --data "$DS" --arch cnn3d --out "$W/bc" --epochs 8 --resume
prev=$W/bc/best.pt
# round  episodes  seconds  plan             fine-tuning epochs
rounds=("1 40 12 overtake 4" "2 60 5 overtake 3" "3 60 5 overtake 3" "4 60 5 overtake_corner 3")
for spec in "${rounds[@]}"; do
  read -r round episodes seconds plan epochs <<<"$spec"
  $RC dagger --data "$DS" --policy "$prev" --round "$round" --episodes "$episodes" \
      --episode-seconds "$seconds" --plan "$plan" --workers 2 --no-progress
  $RC train --data "$DS" --arch cnn3d --out "$W/dagger$round" --epochs "$epochs" --init "$prev" --lr 5e-4 --resume
  prev=$W/dagger$round/best.pt
done
echo "final network: $prev"

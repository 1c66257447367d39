#!/usr/bin/env bash
# Rebuild the shipped 3D-CNN (assets/policies/cnn3d_dagger.pt) from nothing, with
# this project's own commands: the demo's collection, behavioural cloning, then
# four DAgger rounds, each followed by fine-tuning on the aggregate. Everything runs
# under the defaults, which are the real car's: every car drives through the paper
# car's vehicle interface (about 38 ms from the frame to the wheels, a slew-limited
# servo, a hobby ESC) with domain randomisation on, so the DAgger rounds label the
# states a delayed network drives into. The labels are delay-aware already: the
# expert commands the state one mean delay ahead (rc_testbed/world/prediction.py).
# About an hour on a 2-core CPU. CPU training is deterministic under the seed, so on the same
# torch build this is expected to give the same network (see
# assets/policies/README.md for how the shipped file was made). Every step
# resumes: run it again after an interruption.
#
#   tools/train_shipped_policy.sh [WORK_DIR]      (default runs/shipped)
#
# PLAN=no_recovery tools/train_shipped_policy.sh runs/norec runs the same pipeline
# without the recovery sessions: the ablation in the README's closed-loop section.
# LEAD=1 trains each window on the label one 40 ms frame later (delay-aware targets
# derived from the stored columns; on top of the expert's own compensation it aims
# about 78 ms ahead: the ablation of over-compensation).
# DEMO_NOISE=STD (default 0: the recipe of the shipped network) perturbs the executed
# steering of every collected demonstration but the recovery sessions, DART-style, with
# clean labels; the README's ablations show DEMO_NOISE=0.1 is what keeps a network on
# the lane at 80-100 ms, and the next shipped network is to be made with it.
set -euo pipefail
W=${1:-runs/shipped}
RC=${RC:-rc-testbed}
PLAN=${PLAN:-paper}
LEAD=${LEAD:-0}
DEMO_NOISE=${DEMO_NOISE:-0}
DS=$W/dataset

$RC collect --out "$DS" --plan "$PLAN" --episodes 80 --episode-seconds 20 --workers 2 \
    --demo-noise "$DEMO_NOISE" --no-progress
$RC train --data "$DS" --arch cnn3d --out "$W/bc" --epochs 8 --label-lead-frames "$LEAD" --resume
prev=$W/bc/best.pt
# round  episodes  seconds  plan             fine-tuning epochs
rounds=("1 40 12 overtake 4" "2 60 5 overtake 3" "3 60 5 overtake 3" "4 60 5 overtake_corner 3")
# ROUNDS=N keeps the first N rounds (the ablations in the README use ROUNDS=1 and 2).
rounds=("${rounds[@]:0:${ROUNDS:-4}}")
for spec in "${rounds[@]}"; do
  read -r round episodes seconds plan epochs <<<"$spec"
  $RC dagger --data "$DS" --policy "$prev" --round "$round" --episodes "$episodes" \
      --episode-seconds "$seconds" --plan "$plan" --workers 2 --no-progress
  $RC train --data "$DS" --arch cnn3d --out "$W/dagger$round" --epochs "$epochs" --init "$prev" --lr 5e-4 \
      --label-lead-frames "$LEAD" --resume
  prev=$W/dagger$round/best.pt
done
echo "final network: $prev"

#!/usr/bin/env bash
# Rebuild the shipped 3D-CNN (assets/policies/cnn3d_dagger.pt) from nothing, with
# this project's own commands: the demo's collection with DART-style noise on the
# executed commands (clean labels), behavioural cloning, then five DAgger rounds, each
# followed by fine-tuning on the aggregate. Everything runs under the defaults, which
# are the real car's: every car drives through the paper car's vehicle interface
# (about 38 ms from the frame to the wheels, a slew-limited servo, a hobby ESC) with
# domain randomisation on; rounds 2 and 3 let the network drive through an 80 ms chain
# and round 5 through a 100 ms one, so DAgger labels the states a late network drifts into.
# The labels are delay-aware already: the expert commands the state one mean delay
# ahead (rc_testbed/world/prediction.py). About 80 min on a 2-core CPU. CPU training
# is deterministic under the seed, so on the same torch build this is expected to give
# the same network (see assets/policies/README.md for how the shipped file was made).
# Every step resumes: run it again after an interruption.
#
#   tools/train_shipped_policy.sh [WORK_DIR]      (default runs/shipped)
#
# PLAN=no_recovery tools/train_shipped_policy.sh runs/norec runs the same pipeline
# without the recovery sessions: the ablation in the README's closed-loop section.
# LEAD=1 trains each window on the label one 40 ms frame later (delay-aware targets
# derived from the stored columns; on top of the expert's own compensation it aims
# about 78 ms ahead: the ablation of over-compensation).
# DEMO_NOISE=STD (default 0.1) perturbs the executed steering of every collected
# demonstration but the recovery sessions, DART-style, with clean labels; 0 turns it off.
# DELAY_ROUNDS=0 runs every DAgger round at the paper profile's own delay.
# ROUNDS=N keeps the first N DAgger rounds. The network shipped before this recipe
# (2026-12-15: no demonstration noise, four rounds, every one at the paper delay, rounds 2
# and 3 on the overtake plan) is this script as of commit 2451941.
set -euo pipefail
W=${1:-runs/shipped}
RC=${RC:-rc-testbed}
PLAN=${PLAN:-paper}
LEAD=${LEAD:-0}
DEMO_NOISE=${DEMO_NOISE:-0.1}
DS=$W/dataset

$RC collect --out "$DS" --plan "$PLAN" --episodes 80 --episode-seconds 20 --workers 2 \
    --demo-noise "$DEMO_NOISE" --no-progress
$RC train --data "$DS" --arch cnn3d --out "$W/bc" --epochs 8 --label-lead-frames "$LEAD" --resume
prev=$W/bc/best.pt
# round  episodes  seconds  plan  fine-tuning epochs  mean delay (ms; - = the paper profile's 38 ms)
# DELAY_ROUNDS=1 (the default) runs rounds 2 and 3 with the network driving through an 80 ms
# chain and round 5 through a 100 ms one (each randomised x0.75-1.5 like every delay:
# 60-120 and 75-150 ms), so DAgger labels the states a late network drifts into;
# DELAY_ROUNDS=0 runs every round at the paper profile.
if [[ ${DELAY_ROUNDS:-1} == 1 ]]; then slow=80 slower=100; else slow=- slower=-; fi
rounds=("1 40 12 overtake 4 -" "2 60 5 overtake 3 $slow" "3 60 5 overtake_corner 3 $slow"
        "4 60 5 overtake_corner 3 -" "5 60 5 overtake 3 $slower")
rounds=("${rounds[@]:0:${ROUNDS:-5}}")
for spec in "${rounds[@]}"; do
  read -r round episodes seconds plan epochs delay <<<"$spec"
  delay_flag=()
  [[ $delay == - ]] || delay_flag=(--latency-ms "$delay")
  $RC dagger --data "$DS" --policy "$prev" --round "$round" --episodes "$episodes" \
      --episode-seconds "$seconds" --plan "$plan" --workers 2 --no-progress "${delay_flag[@]}"
  $RC train --data "$DS" --arch cnn3d --out "$W/dagger$round" --epochs "$epochs" --init "$prev" --lr 5e-4 \
      --label-lead-frames "$LEAD" --resume
  prev=$W/dagger$round/best.pt
done
echo "final network: $prev"

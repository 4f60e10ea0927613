#!/usr/bin/env bash
# The paper's Fig. 8 comparison on point_mass:reach+obstacle (project issue #5): CAN (the shipped
# point_mass_base frozen, an obstacle module trained with the curriculum) against PPO from
# scratch with the random-level curriculum and with the reverse curriculum.
#   tools/run_comparison.sh can [SEED...]       CAN, seeds 0 1 2 by default
#   tools/run_comparison.sh scratch [SEED...]   PPO from scratch, curriculum (Algorithm 1)
#   tools/run_comparison.sh reverse [SEED...]   PPO from scratch, reverse curriculum
#   tools/run_comparison.sh --print ARM [SEED...]   print the commands, train nothing
#   tools/run_comparison.sh --ray ARM [SEED...]     the seeds as Ray tasks, at once (local Ray:
#                                   one per core); --address HEAD:PORT: on that Ray cluster
# Runs go to runs/comparison/<arm>_seed<k>/ (progress.csv, module, training.png).
# This is the quick, untuned 3-seed version. The fair comparison of issue 19 (one tuning grid for
# every arm, 5 seeds, Kaplan-Meier medians), which section 6 of docs/results.md reports, is
# tools/fair_comparison.py; docs/results.md no longer reads these runs.
#
# The CAN arm uses exactly the trainer arguments of point_mass_obstacle in
# tools/train_modules.sh (clip_upstream, curriculum threshold 0.5) with seeds 0, 1, 2 (not the
# seed that command ships), but it stops 100 iterations after reaching the terminal level (the
# shipped module trains on). The
# baselines are policies trained from scratch (can_train --scratch: no upstream, input every
# instance's S_i, reward every term) with the trainer's PPO defaults (those of the base
# modules) and the same curriculum settings; their budget is 10x the most env steps any CAN
# seed needed to reach the terminal level (read from runs/comparison/can_seed*/progress.csv, so
# run the can arm first), rounded up to a million, and they stop 100 iterations after reaching
# the terminal level.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

print_only=0
ray_args=()
ray=0
while [[ ${1:-} == --* ]]; do
  case $1 in
    --print) print_only=1 ;;
    --ray) ray=1 ;;
    --address) ray=1; ray_args+=(--address "${2:?--address needs HEAD:PORT}"); shift ;;
    *) echo "run_comparison.sh: unknown option $1 (expected --print, --ray, --address)" >&2
       exit 2 ;;
  esac
  shift
done
arm=${1:-}
[[ -n $arm ]] && shift
seeds=("$@")
((${#seeds[@]})) || seeds=(0 1 2)

can_args=$(bash tools/train_modules.sh --print point_mass_obstacle |
  sed -e 's/.*--resume //' -e 's/--module-name [^ ]* //' -e 's/ --seed [0-9]*//' \
    -e 's/--stop-after-terminal [0-9-]*/--stop-after-terminal 100/')
can_steps=$(sed -n 's/.*--total-env-steps \([0-9]*\).*/\1/p' <<<"$can_args")

baseline_budget() {
  # 10x the most env steps a CAN seed needed to reach the terminal level, in millions.
  python - <<'PY'
import csv, glob, math, sys
worst = 0
runs = sorted(glob.glob('runs/comparison/can_seed*/progress.csv'))
for path in runs:
    rows = list(csv.DictReader(open(path)))
    hit = [int(r['env_steps']) for r in rows if float(r['random_level']) >= 1.0]
    if not hit:
        sys.exit(f'{path}: the CAN arm did not reach the terminal level; no baseline budget')
    worst = max(worst, hit[0])
if not runs:
    sys.exit('run the can arm first: tools/run_comparison.sh can')
print(int(math.ceil(10 * worst / 1e6)) * 1_000_000)
PY
}

command_of() {
  local seed=$1
  case $arm in
    can) echo "python -m can_policy.cli.train --task point_mass:reach+obstacle" \
      "--module-name point_mass_obstacle --out-dir runs/comparison --run-name can_seed$seed" \
      "--no-progress --resume --seed $seed $(sed 's/--total-env-steps [0-9]*//' <<<"$can_args")" \
      "--total-env-steps $can_steps" ;;
    scratch|reverse)
      local curriculum=random_level
      [[ $arm == reverse ]] && curriculum=reverse
      echo "python -m can_policy.cli.train --task point_mass:reach+obstacle --scratch" \
        "--module-name point_mass_scratch --out-dir runs/comparison --run-name ${arm}_seed$seed" \
        "--no-progress --resume --seed $seed --curriculum $curriculum --reward-threshold 0.5" \
        "--total-env-steps $base_steps --stop-after-terminal 100" ;;
    *) echo "unknown arm '$arm' (can, scratch, reverse)" >&2; return 1 ;;
  esac
}

if [[ -z $arm ]]; then sed -n '2,11p' "$0"; exit 2; fi
base_steps=0
if [[ $arm == scratch || $arm == reverse ]]; then base_steps=$(baseline_budget); fi
if ((ray && !print_only)); then
  # One job of can_bringup.fanout per seed, the same commands; runs come back to
  # runs/comparison/<arm>_seed<k>/ (logs and records in runs/fanout/).
  for seed in "${seeds[@]}"; do command_of "$seed"; done |
    python -m can_bringup.fanout "${ray_args[@]}"
  exit
fi
for seed in "${seeds[@]}"; do
  cmd=$(command_of "$seed")
  if ((print_only)); then echo "$cmd"; continue; fi
  echo "== $arm seed $seed: $cmd"
  $cmd
done

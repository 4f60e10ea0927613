#!/usr/bin/env bash
# The paper's Fig. 8 comparison on point_mass:reach+obstacle (project issue #5): CAN (the shipped
# point_mass_base frozen, an obstacle module trained with the curriculum) against PPO from
# scratch with the random-level curriculum and with the reverse curriculum.
#   tools/run_comparison.sh can [SEED...]       CAN, seeds 0 1 2 by default
#   tools/run_comparison.sh scratch [SEED...]   PPO from scratch, curriculum (Algorithm 1)
#   tools/run_comparison.sh reverse [SEED...]   PPO from scratch, reverse curriculum
#   tools/run_comparison.sh --print ARM [SEED...]   print the commands, train nothing
# Runs go to runs/comparison/<arm>_seed<k>/ (progress.csv, module, training.png); then
# ./can-env python tools/make_results.py plots them into docs/results.md.
#
# The CAN arm uses exactly the trainer arguments of point_mass_obstacle in
# tools/train_modules.sh. The baseline arms get 10x CAN's step budget. Status (issue #5): not run.
# (1) The baselines cannot run: the trainer only trains a base module (no upstream) on a task
# whose every instance it serves, and a base module sees S_0 (robot + target) only, so
# `--task point_mass:reach+obstacle --instance reach` stops with "instances ['obstacle_0'] ...
# are served by no module". A from-scratch policy needs a trainer mode whose policy input is
# every instance's S_i (as the critic's is) and whose reward is the sum of all terms.
# (2) The shipped obstacle spec trains without a curriculum (Algorithm 1 stalls on this task,
# see tools/train_modules.sh), so "env steps to the terminal level" is not a measure for CAN
# here; the stalled Algorithm 1 runs are plotted in docs/results.md, section 1.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

print_only=0
if [[ ${1:-} == --print ]]; then print_only=1; shift; fi
arm=${1:-}
[[ -n $arm ]] && shift
seeds=("$@")
((${#seeds[@]})) || seeds=(0 1 2)

can_args=$(bash tools/train_modules.sh --print point_mass_obstacle |
  sed -e 's/.*--resume //' -e 's/--module-name [^ ]* //')
can_steps=$(sed -n 's/.*--total-env-steps \([0-9]*\).*/\1/p' <<<"$can_args")
base_steps=$((10 * can_steps))

command_of() {
  local seed=$1
  case $arm in
    can) echo "python -m can_policy.train --task point_mass:reach+obstacle" \
      "--module-name point_mass_obstacle --out-dir runs/comparison --run-name can_seed$seed" \
      "--no-progress --resume --seed $seed $(sed 's/--total-env-steps [0-9]*//' <<<"$can_args")" \
      "--total-env-steps $can_steps" ;;
    scratch|reverse)
      local curriculum=random_level
      [[ $arm == reverse ]] && curriculum=reverse
      echo "python -m can_policy.train --task point_mass:reach+obstacle --instance reach" \
        "--module-name point_mass_scratch --out-dir runs/comparison --run-name ${arm}_seed$seed" \
        "--no-progress --resume --seed $seed --curriculum $curriculum" \
        "--total-env-steps $base_steps --stop-after-terminal 100" ;;
    *) echo "unknown arm '$arm' (can, scratch, reverse)" >&2; return 1 ;;
  esac
}

if [[ -z $arm ]]; then sed -n '2,9p' "$0"; exit 2; fi
for seed in "${seeds[@]}"; do
  cmd=$(command_of "$seed")
  if ((print_only)); then echo "$cmd"; continue; fi
  echo "== $arm seed $seed: $cmd"
  $cmd
done

#!/usr/bin/env bash
# Train the shipped CAN modules with the project's trainer and copy them into can_policy/models.
#   tools/train_modules.sh base        the two base modules (point_mass_base, articulated_base)
#   tools/train_modules.sh attributes  the eight attribute modules, on the shipped bases
#   tools/train_modules.sh NAME...     only those modules (e.g. point_mass_obstacle)
#   tools/train_modules.sh --print NAME...   print each module's trainer command, train nothing
# Each run writes runs/<name>/ (module, progress.csv, training.png, resumable state); a finished
# run is copied to can_policy/models/<name>.{safetensors,json} with its log and plot in
# can_policy/models/logs/<name>/. Run it inside the environment: ./can-env tools/train_modules.sh
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
models=can_policy/models

# name | task | extra trainer arguments (the paper's PPO defaults otherwise: Adam, lr 1e-4,
# minibatch 256, 20 epochs per iteration; curriculum Algorithm 1).
# Attribute modules: task ROBOT:reach+KIND on the frozen shipped ROBOT_base, reward R_0 + R_i.
# Per attribute (the curriculum threshold is on the episode reward R_0 + R_i; a success is +1):
#   obstacle: no curriculum (--curriculum none: every episode at the terminal level 1.0),
#     1.5M env steps, and --action-scale 3 --log-std-init -1.1 (the compensation's mean may
#     reach 3x the default, its initial std stays ~1, as the default's). Why no curriculum: the
#     random level does not order the obstacle's difficulty. Near level 0 the obstacle starts
#     beside the robot and sweeps across its path, so the frozen point-mass base alone scores
#     -1.9 at level 0.05, -3.1 at 0.3, -2.6 at 0.5, -2.1 at 0.7, -1.4 at 1.0 (0.3 per contact
#     step; can_evaluate, 50-100 episodes). Algorithm 1 therefore starts at the hardest setting,
#     and it stalled: threshold 0.8 at level 0.05 (900k env steps), 0.5 at 0.072 (1.2M), 0.0 at
#     0.124 (3M; that module made the contacts at level 1.0 worse than the base alone). Why the
#     larger scale: the shipped bases ask for more than the actuators give on 50-68 % of the
#     steps (median |a_0| 1.4-1.9x the limit), and a_i = a_{i-1} + w_i a^c_i is clipped only
#     at the end, so a small compensation changes nothing. Point mass, 100 episodes at level
#     1.0, contact steps / episodes: base alone 799 / 67, scale 1 (1.5M) 644 / 60, scale 1
#     (2.7M of a 5M run) no better in training reward, scale 3 526 / 48. Logs of every
#     abandoned run in runs/stalled/.
#   door: threshold 0.5, and the obstacle's --action-scale 3 --log-std-init -1.1 (same dead
#     zone: to hold the robot before a closed panel the compensation must cancel a saturated
#     base). A door-contact step costs 0.01 and the base pushes on the closed panel while it
#     waits; with 0.8 the curriculum stalled at level 0.37 (articulated, 570k env steps, queue
#     mean 0.55-0.68), with 0.5 at 0.53 (articulated, 2.3M); runs/stalled/. With 0.5 and scale
#     1 the point mass reached level 1.0 in 590k env steps but only 78 % success there.
#   speed_limit: threshold 0.5 and the obstacle's --action-scale 3 --log-std-init -1.1 (to slow
#     down, the compensation must cancel a saturated base). Far targets cannot be reached in
#     the time limit under L(t) without some excess, so the queue mean stays below 0.8 at high
#     levels: with 0.8 and scale 1 the curriculum stalled at 0.92 (point mass) and 0.77
#     (articulated) after 3M env steps; runs/stalled/.
#   force: the paper's 0.8 (force has no reward term: 0.8 is a success rate).
# The terminal-level evaluation measures the violations either way (docs/results.md).
attribute_args() {
  case $1 in
    *_obstacle) echo "--total-env-steps 1500000 --curriculum none --stop-after-terminal -1" \
      "--action-scale 3 --log-std-init -1.1" ;;
    *_door) echo "--total-env-steps 3000000 --reward-threshold 0.5 --stop-after-terminal 100" \
      "--action-scale 3 --log-std-init -1.1" ;;
    *_speed_limit) echo "--total-env-steps 3000000 --reward-threshold 0.5 --stop-after-terminal 100" \
      "--action-scale 3 --log-std-init -1.1" ;;
    *) echo "--total-env-steps 3000000 --reward-threshold 0.8 --stop-after-terminal 100" ;;
  esac
}

spec() {
  case $1 in
    point_mass_base) echo "point_mass:reach|--total-env-steps 2000000 --stop-after-terminal 150" ;;
    articulated_base) echo "articulated:reach|--total-env-steps 12000000 --stop-after-terminal 300" ;;
    point_mass_*|articulated_*)
      local robot=articulated kind
      [[ $1 == point_mass_* ]] && robot=point_mass
      kind=${1#"${robot}"_}
      echo "$robot:reach+$kind|--upstream reach=$models/${robot}_base $(attribute_args "$1")" ;;
    *) echo "unknown module $1" >&2; return 1 ;;
  esac
}

command_of() {
  local name=$1 line task extra
  line=$(spec "$name")
  task=${line%%|*}
  extra=${line#*|}
  echo "python -m can_policy.train --task $task --module-name $name --out-dir runs" \
    "--run-name $name --no-progress --resume $extra"
}

train_one() {
  local name=$1 line task extra
  line=$(spec "$name")
  task=${line%%|*}
  extra=${line#*|}
  echo "== $name: $task $extra"
  # shellcheck disable=SC2086
  python -m can_policy.train --task "$task" --module-name "$name" --out-dir runs \
    --run-name "$name" --no-progress --resume $extra
  mkdir -p "$models/logs/$name"
  cp "runs/$name/module.safetensors" "$models/$name.safetensors"
  cp "runs/$name/module.json" "$models/$name.json"
  cp "runs/$name/progress.csv" "runs/$name/training.png" "$models/logs/$name/"
}

print_only=0
if [[ ${1:-} == --print ]]; then print_only=1; shift; fi
case ${1:-} in
  base) set -- point_mass_base articulated_base ;;
  attributes) set -- point_mass_obstacle point_mass_door point_mass_speed_limit point_mass_force \
    articulated_obstacle articulated_door articulated_speed_limit articulated_force ;;
  '') sed -n '2,9p' "$0"; exit 2 ;;
esac
for name in "$@"; do
  if ((print_only)); then command_of "$name"; else train_one "$name"; fi
done

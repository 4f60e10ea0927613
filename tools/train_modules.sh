#!/usr/bin/env bash
# Train the shipped CAN modules with the project's trainer and copy them into can_policy/models.
#   tools/train_modules.sh base        the two base modules (point_mass_base, articulated_base)
#   tools/train_modules.sh attributes  the eight attribute modules, on the shipped bases
#   tools/train_modules.sh NAME...     only those modules (e.g. point_mass_obstacle)
# Each run writes runs/<name>/ (module, progress.csv, training.png, resumable state); a finished
# run is copied to can_policy/models/<name>.{safetensors,json} with its log and plot in
# can_policy/models/logs/<name>/. Run it inside the environment: ./can-env tools/train_modules.sh
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
models=can_policy/models

# name | task | extra trainer arguments (the paper's PPO defaults otherwise: Adam, lr 1e-4,
# minibatch 256, 20 epochs per iteration; curriculum Algorithm 1).
spec() {
  case $1 in
    point_mass_base) echo "point_mass:reach|--total-env-steps 2000000 --stop-after-terminal 150" ;;
    articulated_base) echo "articulated:reach|--total-env-steps 12000000 --stop-after-terminal 300" ;;
    point_mass_*|articulated_*)
      local robot=articulated kind
      [[ $1 == point_mass_* ]] && robot=point_mass
      kind=${1#"${robot}"_}
      echo "$robot:reach+$kind|--upstream reach=$models/${robot}_base --total-env-steps 3000000 --stop-after-terminal 100" ;;
    *) echo "unknown module $1" >&2; return 1 ;;
  esac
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

case ${1:-} in
  base) set -- point_mass_base articulated_base ;;
  attributes) set -- point_mass_obstacle point_mass_door point_mass_speed_limit point_mass_force \
    articulated_obstacle articulated_door articulated_speed_limit articulated_force ;;
  '') sed -n '2,8p' "$0"; exit 2 ;;
esac
for name in "$@"; do train_one "$name"; done

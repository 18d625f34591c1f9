#!/usr/bin/env bash
# Set up the workspace (scripts/setup.sh) and run the experiment end to end through the ROS graph
# in lockstep, twice on the same conditions: the paper's method, then the best method of the
# critique study (advice, config/methods.yaml); results in runs/<time>-paper/ and
# runs/<time>-advice/ (runs/latest points at the second), the two side by side in
# runs/<time>-advice/side_by_side.md. Extra arguments go to both `experiment run`s (e.g.
# --mode headless, --seed 7, --conditions 10; not --method, --name or --runs, which the script
# sets).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/setup.sh"
cd "$root"
set +u
# shellcheck disable=SC1091
source install/setup.bash
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
stamp=$(date +%Y%m%d-%H%M%S)
for method in paper advice; do
  python -m lfd_experiment.cli run --method "$method" --name "$stamp-$method" "$@"
done
python -m lfd_experiment.cli side-by-side "runs/$stamp-paper" "runs/$stamp-advice" \
  -o "runs/$stamp-advice/side_by_side.md"

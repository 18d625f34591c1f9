#!/usr/bin/env bash
# Set up the workspace (scripts/setup.sh) and run the paper's experiment end to end through the
# ROS graph in lockstep; results in runs/<name>/, runs/latest points at them. Extra arguments
# go to `experiment run` (e.g. --mode headless, --seed 7, --conditions 10).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/setup.sh"
cd "$root"
set +u
# shellcheck disable=SC1091
source install/setup.bash
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
exec python -m lfd_experiment.cli run "$@"

#!/usr/bin/env bash
# Set up the workspace (scripts/setup.sh) and run the test suite. Extra arguments go to pytest.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/setup.sh"
cd "$root"
set +u
# shellcheck disable=SC1091
source install/setup.bash
set -u
ruff check .
exec python -m pytest test "$@"

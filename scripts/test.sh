#!/usr/bin/env bash
# Set up the workspace (scripts/setup.sh) and run the test suite. Extra arguments go to pytest.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/setup.sh"
# The critique page's browser tests drive Debian's chromium with Playwright (Playwright's own
# browser download is not used). Installed here where it is missing and we are root; elsewhere
# those tests skip and say why (and fail under CI=true).
if [ ! -x /usr/bin/chromium ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "test.sh: installing chromium (apt-get) for the browser tests" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq && apt-get install -y -qq chromium >/dev/null \
      || echo "test.sh: apt-get could not install chromium" >&2
  else
    echo "test.sh: no /usr/bin/chromium and not root: the browser tests will skip" >&2
  fi
fi
# The two-host tests (test/test_two_hosts.py) make network namespaces with iproute2's `ip`,
# part of a standard Debian 12 but not of every minimal image; the same rules.
if ! command -v ip >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "test.sh: installing iproute2 (apt-get) for the two-host tests" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq && apt-get install -y -qq iproute2 >/dev/null \
      || echo "test.sh: apt-get could not install iproute2" >&2
  else
    echo "test.sh: no ip (iproute2) and not root: the two-host tests will skip" >&2
  fi
fi
cd "$root"
set +u
# shellcheck disable=SC1091
source install/setup.bash
set -u
ruff check .
mypy  # mypy.ini: the packages' modules and the launch file
exec python -m pytest test "$@"

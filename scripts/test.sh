#!/usr/bin/env bash
# Set up the workspace (scripts/setup.sh) and run the test suite. Extra arguments go to pytest.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/setup.sh"
# A Debian package some tests need, installed where it is missing and we are root; elsewhere
# those tests skip and say why (and fail under CI=true).
need() {  # need PACKAGE TESTS: install PACKAGE (apt-get) for TESTS
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "test.sh: installing $1 (apt-get) for $2" >&2
    DEBIAN_FRONTEND=noninteractive apt-get update -qq \
      && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$1" >/dev/null \
      || echo "test.sh: apt-get could not install $1" >&2
  else
    echo "test.sh: cannot install $1 (not root, or no apt-get): $2 will skip" >&2
  fi
}
# The critique page's browser tests drive Debian's chromium with Playwright (Playwright's own
# browser download is not used).
[ -x /usr/bin/chromium ] || need chromium "the browser tests"
# The two-host tests (test/test_two_hosts.py) make network namespaces with iproute2's `ip`,
# part of a standard Debian 12 but not of every minimal image.
command -v ip >/dev/null || need iproute2 "the two-host tests"
cd "$root"
set +u
# shellcheck disable=SC1091
source install/setup.bash
set -u
ruff check .
mypy  # mypy.ini: the packages' modules and the launch file
exec python -m pytest test "$@"

"""Test session setup: a ROS domain of the session's own, localhost-only discovery, no strays.

Every test that starts nodes talks only to nodes of this session: the domain id is taken under
a lock file, so that sessions running side by side on one machine never share a domain.
"""

from __future__ import annotations

import fcntl
import os
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

_DOMAIN_IDS = range(20, 100)


def _reserve_domain_id() -> tuple[int, object]:
    for domain_id in _DOMAIN_IDS:
        lock = open(Path(tempfile.gettempdir()) / f"lfd-ros-domain-{domain_id}.lock", "w")  # noqa: SIM115
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        return domain_id, lock
    raise RuntimeError(f"every ROS domain id in {_DOMAIN_IDS} is in use by another test session")


_domain_id, _domain_lock = _reserve_domain_id()
os.environ["ROS_DOMAIN_ID"] = str(_domain_id)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="lfd-ros-log-"))
os.environ.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


# A session ended by SIGTERM (a CI timeout, `kill`) cleans up as on Ctrl-C: pytest's teardown
# stops the nodes and removes the two-host tests' namespaces; by default Python would exit at
# once and leave them behind.
signal.signal(signal.SIGTERM, _interrupt)

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"
# The nodes' Fast DDS profile, for the stand-in services some tests serve too (nodes.init()).
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(CONFIG / "fastdds.xml"))


@pytest.fixture
def repo() -> Path:
    return REPO


@pytest.fixture
def node_processes() -> Iterator[list]:
    """Nodes a test starts go in this list; all of them are stopped when the test ends."""
    processes: list = []
    yield processes
    for process in reversed(processes):
        process.stop()

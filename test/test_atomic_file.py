"""Files written whole or not at all (lfd_learner/atomic_file.py)."""

from __future__ import annotations

import fcntl
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from lfd_learner.atomic_file import remove_orphans, write_atomically


def test_text_and_bytes_replace_the_file_with_a_new_files_permissions(tmp_path: Path) -> None:
    path = tmp_path / "report.md"
    previous = os.umask(0o022)
    try:
        write_atomically(path, "première\n")
        assert path.read_text(encoding="utf-8") == "première\n"
        write_atomically(path, b"\x00\x01")
        assert path.read_bytes() == b"\x00\x01"
        assert stat.S_IMODE(path.stat().st_mode) == 0o644  # 0666 less the umask, not mkstemp's 0600
        os.umask(0o077)
        write_atomically(path, "private")
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    finally:
        os.umask(previous)
    assert [p.name for p in tmp_path.iterdir()] == ["report.md"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "memory.npz"
    write_atomically(path, b"old")

    def fail(*_: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_atomically(path, b"new")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["memory.npz"]


_WRITER = """
import os, signal, sys, time
from pathlib import Path
from lfd_learner import atomic_file
def stop_before_the_rename(*_):
    if sys.argv[2] == "die":
        os.kill(os.getpid(), signal.SIGKILL)  # a kill -9 during a save
    print("writing", flush=True)
    time.sleep(60)  # a save still under way
atomic_file.os.replace = stop_before_the_rename
atomic_file.write_atomically(Path(sys.argv[1]), b"x" * 100_000)
"""


def test_orphaned_temporaries_are_removed_and_a_live_writers_kept(tmp_path: Path) -> None:
    """Issue 13: every kill during a save left a .memory.npz.<hex> file forever."""
    path = tmp_path / "memory.npz"
    write_atomically(path, b"saved")
    for _ in range(3):
        subprocess.run([sys.executable, "-c", _WRITER, str(path), "die"], check=False, timeout=30)
    live = subprocess.Popen([sys.executable, "-c", _WRITER, str(path), "live"], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert live.stdout.readline() == "writing\n"
        other = tmp_path / ".memory.npz.backup"  # not a temporary of ours
        other.write_bytes(b"")
        temporaries = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".memory.npz."))
        assert len(temporaries) == 5
        removed = remove_orphans(path)
        assert len(removed) == 3
        left = sorted(p.name for p in tmp_path.iterdir())
        assert len(left) == 3 and "memory.npz" in left and other.name in left  # and the live one
        assert path.read_bytes() == b"saved"
    finally:
        live.kill()
        live.wait()
    assert len(remove_orphans(path)) == 1  # its writer has died now
    assert remove_orphans(tmp_path / "missing" / "memory.npz") == []


def test_a_temporary_removed_as_an_orphan_before_its_writer_locked_it_is_written_anew(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """remove_orphans may find a temporary just created, not locked yet, and remove it: the
    write then goes to another (without: os.replace found no file)."""
    path = tmp_path / "memory.npz"
    flock = fcntl.flock
    removed: list[Path] = []

    def first_an_orphan_hunt(fd: int, operation: int) -> None:
        if operation == fcntl.LOCK_EX and not removed:
            removed.extend(remove_orphans(path))
        flock(fd, operation)

    monkeypatch.setattr(fcntl, "flock", first_an_orphan_hunt)
    write_atomically(path, b"new")
    assert len(removed) == 1
    assert path.read_bytes() == b"new" and [p.name for p in tmp_path.iterdir()] == ["memory.npz"]

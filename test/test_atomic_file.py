"""Files written whole or not at all (lfd_learner/atomic_file.py)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from lfd_learner.atomic_file import write_atomically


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

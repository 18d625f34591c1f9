"""Files written whole or not at all: a reader sees the old file or the new one, never a part.

A write goes to a temporary file beside the target, `.<name>.<8 hex digits>`, which is renamed
over it. The writer holds an exclusive lock (flock) on the temporary until the rename, so a
temporary that nobody holds locked is one whose writer died (a kill during a save): those are
what remove_orphans removes, safely while other processes write.
"""

from __future__ import annotations

import fcntl
import os
import re
import secrets
from pathlib import Path


def write_atomically(path: Path, data: bytes | str, *, durable: bool = True) -> None:
    """Write data (str as UTF-8) to path: a temporary file beside it, renamed over path; durable:
    the file and the directory flushed to disk too (a power cut then keeps it; without, a
    crash of the process still does). The file gets a new file's permissions (0666 less the
    umask), not the 0600 of tempfile.mkstemp. A failure leaves path as it was."""
    path = Path(path)
    temporary, fd = _locked_temporary(path)
    try:
        view = memoryview(data.encode() if isinstance(data, str) else data)
        while view:
            view = view[os.write(fd, view):]
        if durable:
            os.fsync(fd)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    finally:
        os.close(fd)
    if durable:
        directory = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)


def _locked_temporary(path: Path) -> tuple[Path, int]:
    """A new temporary of path, open and locked (until closed, after the rename). Between its
    creation and the lock, remove_orphans may have taken it for an orphan and removed it: then
    another."""
    while True:
        temporary = path.with_name(f".{path.name}.{secrets.token_hex(4)}")
        fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            if os.stat(temporary).st_ino == os.fstat(fd).st_ino:
                return temporary, fd
        except FileNotFoundError:
            pass
        os.close(fd)


def remove_orphans(path: Path) -> list[Path]:
    """Remove the temporaries of path that writers which died left behind (none that a live
    writer holds); the ones removed."""
    path = Path(path)
    pattern = re.compile(rf"\.{re.escape(path.name)}\.[0-9a-f]{{8}}")
    removed = []
    for candidate in path.parent.iterdir() if path.parent.is_dir() else ():
        if not pattern.fullmatch(candidate.name):
            continue
        try:
            fd = os.open(candidate, os.O_RDONLY)
        except FileNotFoundError:  # renamed meanwhile: its write completed
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # being written
            continue
        else:
            candidate.unlink(missing_ok=True)
            removed.append(candidate)
        finally:
            os.close(fd)
    return removed

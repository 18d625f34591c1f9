"""The memory file: M on disk, written atomically, read back exactly.

Format "lfd-memory", version 1: an uncompressed ZIP archive in numpy's .npz layout (so
numpy.load reads it), with these members, each a .npy array:

    header        0-d unicode array: JSON {"format": "lfd-memory", "version": 1,
                  "lookup": "grouped" | "joint", "revision": <critiques applied>,
                  "observation_names": [...6], "action_names": [...2]}
    observations  float64 (n, 6)   phi, phi_dot, theta_dot, d, d_dot, dr_dot
    actions       float64 (n, 2)   delta_omega_cmd, delta_v_cmd
    trajectory    int64 (n,)       id of the demonstration of each datapoint
    step          int64 (n,)       index of the datapoint within its demonstration
    m             float64 (n, g)   scaling factor per lookup group (g = 2 grouped, 1 joint)

Members are written in this order with fixed timestamps, so the same memory always gives the
same bytes. A file is written to a temporary file beside the target, flushed to disk and renamed
over it: a reader sees the old file or the new one, never a part.
"""

from __future__ import annotations

import io
import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from lfd_learner.atomic_file import write_atomically
from lfd_learner.errors import LfdLearnerError
from lfd_learner.memory import ACTION_NAMES, Memory
from lfd_learner.observations import OBSERVATION_NAMES

FORMAT = "lfd-memory"
VERSION = 1
_ARRAYS = {"observations": np.float64, "actions": np.float64, "trajectory": np.int64,
           "step": np.int64, "m": np.float64}
_EPOCH = (1980, 1, 1, 0, 0, 0)


class MemoryFileError(LfdLearnerError, ValueError):
    """A memory file that cannot be read: missing, corrupt, foreign or of another version."""


def memory_bytes(memory: Memory) -> bytes:
    """The file content of a memory."""
    header = {
        "format": FORMAT,
        "version": VERSION,
        "lookup": memory.lookup,
        "revision": memory.revision,
        "observation_names": list(OBSERVATION_NAMES),
        "action_names": list(ACTION_NAMES),
    }
    members = {"header": np.array(json.dumps(header, sort_keys=True))}
    members.update({name: getattr(memory, name) for name in _ARRAYS})
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        for name, array in members.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, array, allow_pickle=False)
            archive.writestr(zipfile.ZipInfo(f"{name}.npy", _EPOCH), member.getvalue())
    return buffer.getvalue()


def save_memory(memory: Memory, path: Path) -> None:
    """Write the memory to path atomically (temporary file, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, memory_bytes(memory))


def load_memory(path: Path) -> Memory:
    """Read a memory file.

    Raises:
        MemoryFileError: the file is missing, not a memory file, of another version, or its
            content is inconsistent (the message says which and where).
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
            if bad is not None:
                raise MemoryFileError(f"{path}: member {bad} is corrupt (CRC mismatch)")
            names = set(archive.namelist())
            expected = {f"{name}.npy" for name in ("header", *_ARRAYS)}
            if names != expected:
                raise MemoryFileError(
                    f"{path}: not an {FORMAT} file (members {sorted(names)}, expected {sorted(expected)})")
            arrays = {
                name[: -len(".npy")]: np.lib.format.read_array(io.BytesIO(archive.read(name)),
                                                               allow_pickle=False)
                for name in expected
            }
    except FileNotFoundError:
        raise MemoryFileError(f"{path}: no such memory file") from None
    except (zipfile.BadZipFile, zlib.error, NotImplementedError, OSError, ValueError,
            EOFError) as error:  # what zipfile and numpy raise for damaged or odd archives
        raise MemoryFileError(f"{path}: not a readable {FORMAT} file: {error}") from None
    try:
        header = json.loads(str(arrays.pop("header")[()]))
    except (json.JSONDecodeError, TypeError) as error:
        raise MemoryFileError(f"{path}: header is not JSON: {error}") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise MemoryFileError(f"{path}: not an {FORMAT} file (header {header!r})")
    if header.get("version") != VERSION:
        raise MemoryFileError(f"{path}: {FORMAT} version {header.get('version')!r}; "
                              f"this learner reads version {VERSION}")
    if (header.get("observation_names") != list(OBSERVATION_NAMES)
            or header.get("action_names") != list(ACTION_NAMES)):
        raise MemoryFileError(f"{path}: observations or actions are not the ones this learner uses")
    for name, dtype in _ARRAYS.items():
        if arrays[name].dtype != dtype:
            raise MemoryFileError(f"{path}: member {name} is {arrays[name].dtype}, "
                                  f"expected {np.dtype(dtype)}")
    if type(header.get("revision")) is not int:
        raise MemoryFileError(f"{path}: header revision {header.get('revision')!r} is not an integer")
    try:
        return Memory(header["lookup"], revision=header["revision"], **arrays)
    except (KeyError, ValueError, TypeError) as error:
        raise MemoryFileError(f"{path}: inconsistent memory: {error}") from None

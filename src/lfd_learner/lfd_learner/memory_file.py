"""The memory file: M on disk, written atomically, read back exactly.

Format "lfd-memory", version 2: an uncompressed ZIP archive in numpy's .npz layout (so
numpy.load reads it), with these members, each a .npy array:

    header        0-d unicode array: JSON {"format": "lfd-memory", "version": 2,
                  "lookup": "grouped" | "joint", "revision": <critiques applied>,
                  "observation_names": [...6], "action_names": [...2],
                  "origins": ["demonstration", "approved", "operator"],
                  "advice_kinds": ["lead", "turn", "speed"]}
    observations  float64 (n, 6)   phi, phi_dot, theta_dot, d, d_dot, dr_dot
    actions       float64 (n, 2)   delta_omega_cmd, delta_v_cmd
    trajectory    int64 (n,)       id of the trajectory of each datapoint (its episode)
    step          int64 (n,)       index of the datapoint within its trajectory
    m             float64 (n, g)   scaling factor per lookup group (g = 2 grouped, 1 joint)
    commands      float64 (n, 2)   omega_cmd, v_cmd the demonstrator (or the learner) sent
    origin        uint8 (n,)       index into origins: a demonstration, an execution the teacher
                                   approved, or datapoints an advice operator synthesised
    advice        float64 (n, 3)   signed strength of each kind of operator on the datapoint

Version 1 files (without the last three members) are read too: their commands are the deltas
replayed from rest, every datapoint a demonstration without advice.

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
from lfd_learner.memory import ACTION_NAMES, FIELDS, ORIGINS, Memory
from lfd_learner.observations import OBSERVATION_NAMES
from lfd_learner.operators import KINDS

FORMAT = "lfd-memory"
VERSION = 2
_ARRAYS = {1: {name: FIELDS[name] for name in ("observations", "actions", "trajectory", "step", "m")},
           2: FIELDS}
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
        "origins": list(ORIGINS),
        "advice_kinds": list(KINDS),
    }
    members = {"header": np.array(json.dumps(header, sort_keys=True))}
    members.update({name: getattr(memory, name) for name in _ARRAYS[VERSION]})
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
            expected = [{f"{name}.npy" for name in ("header", *arrays)} for arrays in _ARRAYS.values()]
            if names not in expected:
                raise MemoryFileError(f"{path}: not an {FORMAT} file (members {sorted(names)}, "
                                      f"expected {sorted(expected[-1])})")
            arrays = {
                name[: -len(".npy")]: np.lib.format.read_array(io.BytesIO(archive.read(name)),
                                                               allow_pickle=False)
                for name in names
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
    version = header.get("version")
    if version not in _ARRAYS or set(arrays) != set(_ARRAYS[version]):
        raise MemoryFileError(f"{path}: {FORMAT} version {version!r} with members {sorted(arrays)}; "
                              f"this learner reads versions {', '.join(map(str, _ARRAYS))}")
    if (header.get("observation_names") != list(OBSERVATION_NAMES)
            or header.get("action_names") != list(ACTION_NAMES)
            or (version > 1 and (header.get("origins") != list(ORIGINS)
                                 or header.get("advice_kinds") != list(KINDS)))):
        raise MemoryFileError(f"{path}: observations, actions, origins or operators are not the "
                              "ones this learner uses")
    for name, dtype in _ARRAYS[version].items():
        if arrays[name].dtype != dtype:
            raise MemoryFileError(f"{path}: member {name} is {arrays[name].dtype}, "
                                  f"expected {np.dtype(dtype)}")
    if type(header.get("revision")) is not int:
        raise MemoryFileError(f"{path}: header revision {header.get('revision')!r} is not an integer")
    try:
        return Memory(header["lookup"], revision=header["revision"], **arrays)
    except (KeyError, ValueError, TypeError) as error:
        raise MemoryFileError(f"{path}: inconsistent memory: {error}") from None

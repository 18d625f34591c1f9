"""The memory file: exact round trip, same memory same bytes, atomic replacement, clear errors."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lfd_learner.memory import APPROVED, FIELDS, OPERATOR, Memory, Trajectory
from lfd_learner.memory_file import FORMAT, VERSION, MemoryFileError, load_memory, memory_bytes, save_memory

V1 = ("observations", "actions", "trajectory", "step", "m")


def example(lookup: str = "grouped", seed: int = 0) -> Memory:
    """Two demonstrations, an approved execution and operator datapoints, with m and advice."""
    rng = np.random.default_rng(seed)
    memory = Memory.from_demonstrations(
        [(i, Trajectory(rng.normal(size=(k, 6)), rng.normal(size=(k, 2)), rng.normal(size=(k, 2))))
         for i, k in ((3, 5), (8, 4))], lookup)
    memory = memory.with_demonstration(9, Trajectory(rng.normal(size=(2, 6)), rng.normal(size=(2, 2))),
                                       APPROVED)
    memory = memory.with_demonstration(10, Trajectory(rng.normal(size=(1, 6)), rng.normal(size=(1, 2))),
                                       OPERATOR)
    advice = np.zeros((len(memory), 3))
    advice[[1, 4], 0] = [2.0, -1.5]
    return memory.with_update(1.0 + rng.exponential(size=memory.m.shape), advice)


def assert_same(a: Memory, b: Memory) -> None:
    assert (a.lookup, a.revision) == (b.lookup, b.revision)
    for name in FIELDS:
        left, right = getattr(a, name), getattr(b, name)
        assert left.dtype == right.dtype
        np.testing.assert_array_equal(left, right)


@pytest.mark.parametrize("lookup", ["grouped", "joint"])
def test_round_trip_is_exact_and_byte_identical(tmp_path: Path, lookup: str) -> None:
    memory = example(lookup)
    path = tmp_path / "memory.npz"
    save_memory(memory, path)
    loaded = load_memory(path)
    assert_same(loaded, memory)
    again = tmp_path / "again.npz"
    save_memory(loaded, again)
    assert again.read_bytes() == path.read_bytes()


def test_an_empty_memory_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "empty.npz"
    save_memory(Memory.empty(), path)
    assert_same(load_memory(path), Memory.empty())


def test_the_same_memory_gives_the_same_bytes(tmp_path: Path) -> None:
    first, second = example(seed=4), example(seed=4)
    assert first is not second
    assert memory_bytes(first) == memory_bytes(second)
    save_memory(first, tmp_path / "a.npz")
    os.utime(tmp_path, (0, 0))  # whatever the clock says, the content carries no time
    save_memory(second, tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert memory_bytes(example(seed=5)) != memory_bytes(first)


def test_the_file_is_numpys_npz_with_a_documented_header(tmp_path: Path) -> None:
    path = tmp_path / "memory.npz"
    memory = example()
    save_memory(memory, path)
    with np.load(path, allow_pickle=False) as archive:
        assert sorted(archive.files) == ["actions", "advice", "commands", "header", "m", "observations",
                                         "origin", "step", "trajectory"]
        header = json.loads(str(archive["header"]))
        np.testing.assert_array_equal(archive["m"], memory.m)
        np.testing.assert_array_equal(archive["origin"], [0] * 9 + [1, 1, 2])
        np.testing.assert_array_equal(archive["advice"], memory.advice)
    assert header == {"format": FORMAT, "version": VERSION, "lookup": "grouped", "revision": 1,
                      "observation_names": ["phi", "phi_dot", "theta_dot", "d", "d_dot", "dr_dot"],
                      "action_names": ["delta_omega_cmd", "delta_v_cmd"],
                      "origins": ["demonstration", "approved", "operator"],
                      "advice_kinds": ["lead", "turn", "speed"]}


def test_a_version_1_file_is_read_as_demonstrations_without_advice(tmp_path: Path) -> None:
    """Version 1 had no commands, origins or advice: the commands are the deltas replayed from
    rest, trajectory by trajectory."""
    rng = np.random.default_rng(3)
    actions = rng.normal(size=(5, 2))
    old = Memory.from_demonstrations([(1, Trajectory(rng.normal(size=(3, 6)), actions[:3])),
                                      (2, Trajectory(rng.normal(size=(2, 6)), actions[3:]))])
    path = tmp_path / "memory.npz"
    path.write_bytes(archive(members(old, version=1)))
    loaded = load_memory(path)
    np.testing.assert_array_equal(loaded.commands, np.vstack([np.cumsum(actions[:3], axis=0),
                                                              np.cumsum(actions[3:], axis=0)]))
    np.testing.assert_array_equal(loaded.origin, np.zeros(5))
    np.testing.assert_array_equal(loaded.advice, np.zeros((5, 3)))
    np.testing.assert_array_equal(loaded.m, old.m)


def test_saving_replaces_the_old_file_and_creates_missing_directories(tmp_path: Path) -> None:
    path = tmp_path / "new" / "dir" / "memory.npz"
    save_memory(example(seed=1), path)
    save_memory(example(seed=2), path)
    assert_same(load_memory(path), example(seed=2))
    assert os.listdir(path.parent) == ["memory.npz"]


def test_a_failed_rename_leaves_the_old_file_and_no_temporary(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "memory.npz"
    save_memory(example(seed=1), path)
    before = path.read_bytes()

    def fail(source: str, target: str) -> None:
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk on fire"):
        save_memory(example(seed=2), path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["memory.npz"]


def test_a_write_that_fails_midway_leaves_the_old_file_and_no_temporary(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "memory.npz"
    save_memory(example(seed=1), path)
    before = path.read_bytes()

    def fail(fd: int) -> None:  # the new content is partly on its way to the disk
        raise OSError("I/O error")

    monkeypatch.setattr(os, "fsync", fail)
    with pytest.raises(OSError, match="I/O error"):
        save_memory(example(seed=2), path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["memory.npz"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_an_unwritable_directory_leaves_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "memory.npz"
    save_memory(example(seed=1), path)
    before = path.read_bytes()
    tmp_path.chmod(0o500)
    try:
        with pytest.raises(PermissionError):
            save_memory(example(seed=2), path)
    finally:
        tmp_path.chmod(0o700)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["memory.npz"]


def test_no_room_for_the_temporary_leaves_the_old_file(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """The unwritable directory as root sees it (root may write into a 0500 directory)."""
    path = tmp_path / "memory.npz"
    save_memory(example(seed=1), path)
    before = path.read_bytes()

    real_open = os.open

    def refuse(file: object, flags: int, *args: object) -> int:
        if flags & os.O_CREAT:
            raise PermissionError(f"cannot create {file}")
        return real_open(file, flags, *args)

    monkeypatch.setattr(os, "open", refuse)
    with pytest.raises(PermissionError):
        save_memory(example(seed=2), path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["memory.npz"]


def archive(members: dict[str, np.ndarray], compression: int = zipfile.ZIP_STORED) -> bytes:
    """A zip of .npy members like the memory file's, with any content."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression) as zip_file:
        for name, array in members.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(array), allow_pickle=False)
            zip_file.writestr(f"{name}.npy", member.getvalue())
    return buffer.getvalue()


def members(memory: Memory, **header_changes: object) -> dict[str, np.ndarray]:
    header = {"format": FORMAT, "version": VERSION, "lookup": memory.lookup,
              "revision": memory.revision,
              "observation_names": ["phi", "phi_dot", "theta_dot", "d", "d_dot", "dr_dot"],
              "action_names": ["delta_omega_cmd", "delta_v_cmd"],
              "origins": ["demonstration", "approved", "operator"],
              "advice_kinds": ["lead", "turn", "speed"], **header_changes}
    arrays = V1 if header["version"] == 1 else FIELDS
    return {"header": np.array(json.dumps(header)), **{name: getattr(memory, name) for name in arrays}}


def test_the_test_archive_is_a_valid_memory_file(tmp_path: Path) -> None:
    path = tmp_path / "memory.npz"
    path.write_bytes(archive(members(example())))
    assert_same(load_memory(path), example())  # so the variants below differ only as they say


def corrupt(memory_file: bytes, offset: int = 200) -> bytes:
    """One byte flipped, offset bytes after the observations member's name in its local header
    (200: inside its array data; 18: the first bytes of its deflate stream, if compressed)."""
    data = bytearray(memory_file)
    data[data.index(b"observations.npy") + offset] ^= 0xFF
    return bytes(data)


def changed(name: str, value: np.ndarray) -> bytes:
    return archive({**members(example()), name: value})


@pytest.mark.parametrize(("content", "message"), [
    (b"", "not a readable lfd-memory file"),
    (b"phi,phi_dot\n1,2\n", "not a readable lfd-memory file"),
    (memory_bytes(example())[:400], "not a readable lfd-memory file"),
    (memory_bytes(example())[:-30], "not a readable lfd-memory file"),
    (corrupt(memory_bytes(example())), "corrupt"),
    (corrupt(archive(members(example()), zipfile.ZIP_DEFLATED), 18), "not a readable.*decompressing"),
    (archive({"x": np.zeros(3), "y": np.ones(2)}), "not an lfd-memory file"),
    (archive({**members(example()), "extra": np.zeros(1)}), "not an lfd-memory file"),
    (archive(members(example(), format="lfd-dataset")), "not an lfd-memory file"),
    (archive(members(example(), version=3)), "version 3 .*; this learner reads versions 1, 2"),
    (archive({name: a for name, a in members(example()).items() if name != "advice"}),
     "not an lfd-memory file"),
    (archive({**members(example(), version=1), "header": members(example())["header"]}),
     "version 2 with members .*; this learner reads versions 1, 2"),
    (archive(members(example(), action_names=["v", "omega"])), "actions, origins or operators are not"),
    (archive(members(example(), advice_kinds=["lead"])), "actions, origins or operators are not"),
    (changed("origin", np.full(12, 3, np.uint8)), "inconsistent memory: memory origin must be one of"),
    (changed("advice", np.full((12, 3), np.nan)), "inconsistent memory: .*advice must be finite"),
    (changed("header", np.array("{no json")), "header is not JSON"),
    (changed("header", np.array([1.0, 2.0])), "header is not JSON"),
    (changed("header", np.array("[1, 2]")), "not an lfd-memory file"),
    (changed("m", np.ones((12, 2), np.float32)), "member m is float32, expected float64"),
    (changed("trajectory", np.ones(12)), "member trajectory is float64, expected int64"),
    (changed("m", np.ones((11, 2))), "inconsistent memory: memory m has shape"),
    (changed("m", np.zeros((12, 2))), "inconsistent memory: .* >= 1"),
    (archive(members(example(), lookup="nearest")), "inconsistent memory: unknown lookup"),
    (archive(members(example(), revision="3")), "revision '3' is not an integer"),
])
def test_unusable_files_give_a_clear_error(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "memory.npz"
    path.write_bytes(content)
    with pytest.raises(MemoryFileError, match=message) as error:
        load_memory(path)
    assert str(path) in str(error.value)


def test_a_missing_file_or_a_directory_gives_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(MemoryFileError, match="no such memory file"):
        load_memory(tmp_path / "missing.npz")
    with pytest.raises(MemoryFileError, match="not a readable"):
        load_memory(tmp_path)

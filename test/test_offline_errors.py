"""What the offline tools do with bags and files that cannot give what is asked: a clear message
on stderr naming the bag and what is wrong, exit status 1 (2 for a usage error), and no output
file written (an existing one is left as it was)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from lfd_bag.offline_cli import main
from lfd_experiment.graph import executable_path
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.memory import APPROVED, Memory, Trajectory
from lfd_learner.memory_file import memory_bytes, save_memory
from offline_bags import DT_NS, TestBag, commands, states

from lfd_msgs.msg import EpisodeEvent

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
OLD_OUTPUT = b"what was there before"


def train_episode(bag: TestBag, episode_id: int, start_ns: int, steps: int = 10,
                  phase: str = "train") -> int:
    """An episode with its inputs and a command per step; its end stamp."""
    bag.episode(EpisodeEvent.START, episode_id, phase, start_ns)
    for i, (state, command) in enumerate(zip(states(steps + 1, episode_id), commands(steps + 1),
                                             strict=True)):
        bag.inputs(start_ns + i * DT_NS, state)
        bag.command(start_ns + i * DT_NS, command)
    end_ns = start_ns + steps * DT_NS
    bag.episode(EpisodeEvent.END, episode_id, phase, start_ns, end_ns, steps,
                EpisodeEvent.OUTCOME_SUCCESS)
    return end_ns


def fails(capsys: pytest.CaptureFixture[str], output: Path, *args: object) -> str:
    """Run the tool, which must fail with status 1 leaving output as it was; its stderr."""
    output.write_bytes(OLD_OUTPUT)
    assert main([*map(str, args), "-o", str(output), "--params", str(PARAMETERS)]) == 1
    assert output.read_bytes() == OLD_OUTPUT
    assert not [p for p in output.parent.iterdir() if p.name.startswith(f".{output.name}.")], \
        "a temporary file was left behind"
    return capsys.readouterr().err


def test_a_bag_without_the_topics_a_demonstration_needs(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    with TestBag(tmp_path / "bag") as bag:
        for i, state in enumerate(states(10)):
            bag.inputs(i * DT_NS, state)  # odometry and ball poses, no cmd_vel
    error = fails(capsys, tmp_path / "memory.npz", "memory", tmp_path / "bag")
    assert f"{tmp_path / 'bag'} has no topic /cmd_vel" in error
    assert "--remap" in error
    # Under another name, --remap finds it; here there is none under any name.
    error = fails(capsys, tmp_path / "memory.npz", "memory", tmp_path / "bag", "--remap",
                  "cmd_vel:=/teleop/cmd_vel")
    assert "has no topic /teleop/cmd_vel" in error


def test_a_bag_without_demonstration_boundaries_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Neither marks nor episodes: one long demonstration over idle time would be worse than none."""
    with TestBag(tmp_path / "bag") as bag:
        for i, (state, command) in enumerate(zip(states(10), commands(10), strict=True)):
            bag.inputs(i * DT_NS, state)
            bag.command(i * DT_NS, command)
    for command in ("memory", "rebuild"):
        error = fails(capsys, tmp_path / "memory.npz", command, tmp_path / "bag")
        assert f"{tmp_path / 'bag'} has no demonstration boundaries" in error
        assert "/lfd/demonstration (`teach demo start|stop`)" in error and "--gap SECONDS" in error


def test_a_bag_with_no_demonstration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with TestBag(tmp_path / "bag") as bag:
        train_episode(bag, 1, 10**9, phase="test")
    error = fails(capsys, tmp_path / "memory.npz", "memory", tmp_path / "bag")
    assert "no demonstration" in error and "train" in error


def test_gap_is_an_option_of_the_commands_that_split_runs_only(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A rebuild reads bags with episodes or marks only, which are never split into runs."""
    with pytest.raises(SystemExit) as exit_:
        main(["rebuild", str(tmp_path / "bag"), "-o", str(tmp_path / "m.npz"), "--gap", "0.5"])
    assert exit_.value.code == 2
    assert "unrecognized arguments: --gap 0.5" in capsys.readouterr().err
    for command in ("memory", "evaluate"):
        assert "--gap SECONDS" in subcommand_help(command, capsys)
    assert "--gap" not in subcommand_help("rebuild", capsys)


def subcommand_help(command: str, capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    return capsys.readouterr().out


def test_a_corrupt_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with TestBag(tmp_path / "bag") as bag:
        train_episode(bag, 1, 10**9, steps=40)
    mcap = tmp_path / "bag" / "bag_0.mcap"
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2  # inside the chunk of messages
    data[middle:middle + 16] = bytes(b ^ 0xFF for b in data[middle:middle + 16])
    mcap.write_bytes(bytes(data))
    error = fails(capsys, tmp_path / "memory.npz", "memory", tmp_path / "bag")
    assert f"cannot read the bag {tmp_path / 'bag'}" in error
    assert "not a readable MCAP file" in error and "crc validation failed" in error

    mcap.write_bytes(bytes(data[: len(data) // 3]))  # cut short
    error = fails(capsys, tmp_path / "memory.npz", "memory", tmp_path / "bag")
    assert "not a readable MCAP file" in error

    (tmp_path / "empty").mkdir()
    error = fails(capsys, tmp_path / "memory.npz", "memory", tmp_path / "empty")
    assert "neither an MCAP file nor a bag with a metadata.yaml" in error


def critique_bag(path: Path, critiqued: int, *, revision: int = 1, updated: int = 4,
                 decisions: bool = True, status: tuple[int, int] | None = None) -> None:
    """A train episode (1, ten datapoints), an episode the learner drove (2) with its decisions
    (if decisions), a critique of episode critiqued (steps 0 and 1 bad: four scaling factors
    raised) claiming to leave the memory at revision with updated factors raised, and the
    memory status (datapoints, revision) if given."""
    with TestBag(path) as bag:
        train_episode(bag, 1, 10**9)
        end_ns = train_episode(bag, 2, 2 * 10**9, phase="critique")
        if decisions:
            for i in range(11):
                observation = np.array([0.1 * i, 0.01, 0.0, 2.0 - 0.1 * i, -0.1, 0.04])
                step = Step(2 * 10**9 + i * DT_NS, i, observation, Command(0.1, 0.0), (i % 10, i % 10),
                            (0.01, 0.02))
                bag.decision(step, 2, 0)
        bag.critique(critiqued, [0, 1, 2], [0.0, 0.0, 1.0], revision, updated, log_ns=end_ns + 10**6)
        if status is not None:
            bag.status(*status, log_ns=end_ns + 2 * 10**6)


def test_a_consistent_critique_is_rebuilt(tmp_path: Path) -> None:
    """The control of the tests below: the same bag, consistent, rebuilds."""
    critique_bag(tmp_path / "bag", critiqued=2, status=(10, 1))
    assert main(["rebuild", str(tmp_path / "bag"), "-o", str(tmp_path / "memory.npz"),
                 "--params", str(PARAMETERS)]) == 0


@pytest.mark.parametrize(("bag", "reason"), [
    ({"critiqued": 2, "decisions": False},
     "critique 1, of episode 2: the bag has no lfd/decision of that episode"),
    ({"critiqued": 7}, "critique 1, of episode 7: the episode did not end before it in the bag"),
    ({"critiqued": 2, "revision": 5},
     "rebuilt revision 1 with 4 scaling factors raised and 0 advised; the learner reported "
     "revision 5 with 4 and 0"),
    ({"critiqued": 2, "updated": 3},
     "rebuilt revision 1 with 4 scaling factors raised and 0 advised; the learner reported "
     "revision 1 with 3 and 0"),
    ({"critiqued": 2, "status": (10, 3)},
     "the learner's last memory status had 10 datapoints at revision 3; rebuilt: 10 at revision 1"),
])
def test_a_critique_the_bag_cannot_rebuild(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                           bag: dict, reason: str) -> None:
    critique_bag(tmp_path / "bag", **bag)
    error = fails(capsys, tmp_path / "memory.npz", "rebuild", tmp_path / "bag")
    assert f"{tmp_path / 'bag'}" in error
    assert reason in error


def test_a_memory_that_cannot_be_evaluated(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with TestBag(tmp_path / "bag") as bag:
        train_episode(bag, 1, 10**9)
    (tmp_path / "broken.npz").write_bytes(b"not a memory")
    error = fails(capsys, tmp_path / "out.csv", "evaluate", tmp_path / "bag", "--memory",
                  tmp_path / "broken.npz")
    assert "not a readable lfd-memory file" in error
    save_memory(Memory.empty(), tmp_path / "empty.npz")
    error = fails(capsys, tmp_path / "out.csv", "evaluate", tmp_path / "bag", "--memory",
                  tmp_path / "empty.npz")
    assert "the memory is empty" in error


def test_the_executable_exits_non_zero(tmp_path: Path) -> None:
    """`ros2 run lfd_bag offline`: 1 with the reason for what cannot be done, 2 for bad usage."""
    command = [str(executable_path("lfd_bag", "offline"))]
    result = subprocess.run([*command, "memory", str(tmp_path / "missing"), "-o", str(tmp_path / "m.npz"),
                             "--params", str(PARAMETERS)], capture_output=True, text=True, timeout=60,
                            check=False)
    assert result.returncode == 1
    assert result.stderr.startswith(f"offline memory: error: cannot read the bag {tmp_path / 'missing'}")
    assert not (tmp_path / "m.npz").exists()
    result = subprocess.run([*command, "memory", str(tmp_path)], capture_output=True, text=True,
                            timeout=60, check=False)
    assert result.returncode == 2
    assert "the following arguments are required: -o/--output" in result.stderr
    result = subprocess.run([*command, "--help"], capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 0 and "rebuild" in result.stdout and "evaluate" in result.stdout


def test_drop_writes_the_memory_without_the_origins(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(1)
    demonstration, execution = (Trajectory(rng.normal(size=(k, 6)), rng.normal(size=(k, 2))) for k in (3, 2))
    memory = Memory.from_demonstrations([(1, demonstration)]).with_demonstration(2, execution, APPROVED)
    save_memory(memory, tmp_path / "memory.npz")
    output = tmp_path / "demonstrations.npz"
    assert main(["drop", str(tmp_path / "memory.npz"), "--origin", "approved", "-o", str(output)]) == 0
    assert "3 datapoints; by origin 3 demonstration" in capsys.readouterr().out
    assert output.read_bytes() == memory_bytes(memory.without([APPROVED]))
    with pytest.raises(SystemExit):
        main(["drop", str(tmp_path / "memory.npz"), "--origin", "taught", "-o", str(output)])
    assert "invalid choice: 'taught'" in capsys.readouterr().err
    assert main(["drop", str(tmp_path / "missing.npz"), "--origin", "approved", "-o", str(output)]) == 1
    assert capsys.readouterr().err.startswith("offline drop: error:")

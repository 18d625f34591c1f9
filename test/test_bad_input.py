"""Issue 13's bad files and arguments: every node and command-line tool answers them with one line
naming the problem and a non-zero exit status, no traceback (46 of 108 cases printed one). Each
case runs the installed executable as a user would, from the workspace root; they run a few at
a time. Also: an integer where a float is declared (`control_rate: 25`) is taken."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import zipfile
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from lfd_experiment.graph import executable_path, node_process, ros_arguments
from lfd_experiment.run_directory import write_parameters
from lfd_learner.memory import Memory, Trajectory
from lfd_learner.memory_file import memory_bytes
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from ros_helpers import call_service, spinning_node

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config" / "lfd.yaml"
TIMEOUT = 30.0
# Lines a node logs through rcl/rclpy; the one line of the refusal is none of them.
_LOG_PREFIXES = ("[INFO]", "[WARN]", "[ERROR] [", "[DEBUG]")


def memory_file_bytes() -> bytes:
    rng = np.random.default_rng(0)
    return memory_bytes(
        Memory.from_demonstrations(
            [(1, Trajectory(rng.normal(size=(20, 6)), rng.normal(size=(20, 2)) * 0.05))]
        )
    )


def foreign_zip(**members: bytes) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def foreign_npz() -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, observations=np.zeros((3, 6)))
    return buffer.getvalue()


def parameter_file(directory: Path, node: str, **values: object) -> Path:
    """config/lfd.yaml with these values in the node's section (its paths made absolute)."""
    path = directory / f"{node}-{'-'.join(values)}-{abs(hash(repr(values)))}.yaml"
    write_parameters(CONFIG, path, {node: values})
    return path


class Files:
    """The bad (and good) files the cases use, made once in a directory of the module's."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        good = memory_file_bytes()
        self.memory = {
            name: self._write(f"{name}.npz", data)
            for name, data in {
                "truncated": good[: len(good) // 2],
                "random": os.urandom(4096),
                "empty": b"",
                "text": b"not a memory\n",
                "foreign_zip": foreign_zip(**{"x.txt": b"x"}),
                "foreign_npz": foreign_npz(),
                "good": good,
            }.items()
        }
        (directory / "a_directory.npz").mkdir()
        self.memory["a_directory"] = directory / "a_directory.npz"
        self.not_yaml = self._write("not.yaml", b"::: [ not yaml")
        self.csv = self._write("conditions.csv", b"garbage\n1,2\n")
        self.bags = {
            "wrong_type": self._bag(
                "wrong_type",
                "rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths: 5\n",
            ),
            "a_list": self._bag("a_list", "- 1\n- 2\n"),
            "random_mcap": self._bag(
                "random_mcap",
                "rosbag2_bagfile_information:\n  storage_identifier: "
                "mcap\n  relative_file_paths: [random_mcap_0.mcap]\n",
                os.urandom(3000),
            ),
        }

    def _write(self, name: str, data: bytes) -> Path:
        path = self.directory / name
        path.write_bytes(data)
        return path

    def _bag(self, name: str, metadata: str, mcap: bytes | None = None) -> Path:
        path = self.directory / name
        path.mkdir()
        (path / "metadata.yaml").write_text(metadata)
        if mcap is not None:
            (path / f"{name}_0.mcap").write_bytes(mcap)
        return path

    def parameters(self, node: str, **values: object) -> Path:
        return parameter_file(self.directory, node, **values)


def node(package: str, executable: str, params: Path = CONFIG, **parameters: object) -> list[str]:
    return [
        str(executable_path(package, executable)),
        *ros_arguments([params], parameters, node_name=executable),
    ]


def learner(files: Files, params: Path = CONFIG, **parameters: object) -> list[str]:
    return node(
        "lfd_learner", "learner", params, **{"memory_file": str(files.directory / "none.npz"), **parameters}
    )


def tool(package: str, executable: str, *arguments: object) -> list[str]:
    return [str(executable_path(package, executable)), *map(str, arguments)]


def experiment(*arguments: object) -> list[str]:
    return [sys.executable, "-m", "lfd_experiment.cli", *map(str, arguments)]


Case = Callable[[Files], list[str]]
# (id, command, what the one line must say)
CASES: list[tuple[str, Case, str]] = [
    *[
        (
            f"learner memory file {name}",
            lambda f, n=name: learner(f, memory_file=str(f.memory[n])),
            "not a readable lfd-memory file",
        )
        for name in ("truncated", "random", "empty", "text", "foreign_zip", "foreign_npz", "a_directory")
    ],
    *[
        (
            f"{executable} control_rate {value!r}",
            lambda f, p=package, e=executable, v=value: (
                node(p, e, f.parameters(e, control_rate=v), memory_file=str(f.directory / "none.npz"))
                if e == "learner"
                else node(p, e, f.parameters(e, control_rate=v))
            ),
            reason,
        )
        for package, executable in (
            ("lfd_learner", "learner"),
            ("lfd_sim", "simulator"),
            ("lfd_sim", "teacher"),
        )
        for value, reason in (
            (0, "control_rate: must be > 0"),
            (-1.0, "control_rate: must be > 0"),
            (float("nan"), "control_rate: must be finite"),
            ("fast", "control_rate: must be a number"),
        )
    ],
    (
        "learner input_timeout -1",
        lambda f: learner(f, f.parameters("learner", input_timeout=-1.0)),
        "input_timeout: must be > 0",
    ),
    ("learner kappa -0.1", lambda f: learner(f, f.parameters("learner", kappa=-0.1)), "kappa: must be > 0"),
    (
        "learner lookup",
        lambda f: learner(f, f.parameters("learner", lookup="nearest")),
        "lookup: must be one of grouped, joint",
    ),
    (
        "learner drive_phases not a list",
        lambda f: learner(f, f.parameters("learner", drive_phases="test")),
        "drive_phases: must be a list of strings",
    ),
    (
        "learner traces_kept 0",
        lambda f: learner(f, f.parameters("learner", traces_kept=0)),
        "traces_kept: must be >= 1",
    ),
    (
        "learner position_limit 0",
        lambda f: learner(f, f.parameters("learner", position_limit=0.0)),
        "position_limit: must be > 0",
    ),
    ("learner malformed -p", lambda f: [*learner(f), "-p", "kappa"], "parameter override"),
    ("learner params file missing", lambda f: learner(f, f.directory / "missing.yaml"), "params file"),
    ("learner params file not yaml", lambda f: learner(f, f.not_yaml), "params file"),
    (
        "simulator initial conditions missing",
        lambda f: node("lfd_sim", "simulator", initial_conditions=str(f.directory / "missing.csv")),
        "cannot read initial conditions",
    ),
    (
        "simulator initial conditions garbage",
        lambda f: node("lfd_sim", "simulator", initial_conditions=str(f.csv)),
        "columns ['garbage']",
    ),
    (
        "simulator clock_mode",
        lambda f: node("lfd_sim", "simulator", f.parameters("simulator", clock_mode="fast")),
        "clock_mode: must be one of realtime, lockstep",
    ),
    (
        "simulator alpha 2",
        lambda f: node("lfd_sim", "simulator", f.parameters("simulator", alpha=2.0)),
        "alpha: must be >= 0 and <= 1",
    ),
    (
        "simulator bounds",
        lambda f: node("lfd_sim", "simulator", f.parameters("simulator", x_min=9.0)),
        "world parameter bounds is out of range",
    ),
    (
        "teacher k_phi -1",
        lambda f: node("lfd_sim", "teacher", f.parameters("teacher", k_phi=-1.0)),
        "k_phi: must be >= 0",
    ),
    (
        "critic max_episodes 0",
        lambda f: node("lfd_critic", "critic", f.parameters("critic", max_episodes=0)),
        "max_episodes: must be >= 1",
    ),
    (
        "critic learner_timeout",
        lambda f: node("lfd_critic", "critic", f.parameters("critic", learner_timeout="x")),
        "learner_timeout: must be a number",
    ),
    (
        "critic queue_depth 1.5",
        lambda f: node("lfd_critic", "critic", f.parameters("critic", queue_depth=1.5)),
        "queue_depth: must be an integer",
    ),
    (
        "recorder chunk_size 0",
        lambda f: node("lfd_bag", "recorder", output=str(f.directory / "bag1"), chunk_size=0),
        "chunk_size: must be >= 1",
    ),
    (
        "recorder compression lz4",
        lambda f: node("lfd_bag", "recorder", output=str(f.directory / "bag2"), compression="lz4"),
        "compression: must be one of none, zstd",
    ),
    (
        "recorder output exists",
        lambda f: node("lfd_bag", "recorder", output=str(f.directory)),
        "exists already",
    ),
    ("player no bag", lambda f: node("lfd_bag", "player"), "parameter bag"),
    (
        "player missing bag",
        lambda f: node("lfd_bag", "player", bag=str(f.directory / "none")),
        "neither an MCAP file nor a bag",
    ),
    *[
        (f"player bag {name}", lambda f, n=name: node("lfd_bag", "player", bag=str(f.bags[n])), reason)
        for name, reason in (
            ("wrong_type", "relative_file_paths is 5"),
            ("a_list", "is not rosbag2 metadata"),
            ("random_mcap", "not a readable MCAP file"),
        )
    ],
    (
        "player rate -1",
        lambda f: node("lfd_bag", "player", bag=str(f.bags["random_mcap"]), rate=-1.0),
        "rate: must be >= 0",
    ),
    *[
        (
            f"offline memory bag {name}",
            lambda f, n=name: tool(
                "lfd_bag", "offline", "memory", f.bags[n], "-o", f.directory / "out.npz", "--params", CONFIG
            ),
            reason,
        )
        for name, reason in (
            ("wrong_type", "relative_file_paths is 5"),
            ("a_list", "is not rosbag2 metadata"),
            ("random_mcap", "not a readable MCAP file"),
        )
    ],
    (
        "offline memory params missing",
        lambda f: tool(
            "lfd_bag",
            "offline",
            "memory",
            f.bags["random_mcap"],
            "-o",
            f.directory / "out.npz",
            "--params",
            f.directory / "missing.yaml",
        ),
        "cannot read parameter file",
    ),
    (
        "offline memory params wrong type",
        lambda f: tool(
            "lfd_bag",
            "offline",
            "memory",
            f.bags["random_mcap"],
            "-o",
            f.directory / "out.npz",
            "--params",
            f.parameters("learner", control_rate="fast"),
        ),
        "control_rate must be a finite number > 0",
    ),
    (
        "offline memory kappa -0.1",
        lambda f: tool(
            "lfd_bag",
            "offline",
            "memory",
            f.bags["random_mcap"],
            "-o",
            f.directory / "out.npz",
            "--params",
            f.parameters("learner", kappa=-0.1),
        ),
        "kappa must be finite and > 0",
    ),
    *[
        (
            f"offline evaluate --gap {gap}",
            lambda f, g=gap: tool(
                "lfd_bag",
                "offline",
                "evaluate",
                f.bags["random_mcap"],
                "--memory",
                f.memory["good"],
                "-o",
                f.directory / "out.csv",
                "--gap",
                g,
            ),
            "--gap: must be a number of seconds above 0",
        )
        for gap in ("-1", "0", "nan", "soon")
    ],
    (
        "offline evaluate memory truncated",
        lambda f: tool(
            "lfd_bag",
            "offline",
            "evaluate",
            f.bags["random_mcap"],
            "--memory",
            f.memory["truncated"],
            "-o",
            f.directory / "out.csv",
            "--params",
            CONFIG,
        ),
        "not a readable lfd-memory file",
    ),
    (
        "offline reindex missing",
        lambda f: tool("lfd_bag", "offline", "reindex", f.directory / "none"),
        "not a bag directory with MCAP files",
    ),
    (
        "offline reindex random mcap",
        lambda f: tool("lfd_bag", "offline", "reindex", f.bags["random_mcap"]),
        "not a readable MCAP file",
    ),
    (
        "experiment report missing run",
        lambda f: experiment("report", f.directory / "no-run"),
        "No such file or directory",
    ),
    (
        "experiment report bad bag",
        lambda f: experiment("report", f.directory, "--bag", f.bags["random_mcap"]),
        "not a readable MCAP file",
    ),
    (
        "experiment run conditions -1",
        lambda f: experiment(
            "run", "--mode", "headless", "--runs", f.directory / "runs", "--conditions", "-1"
        ),
        "--conditions: must be a whole number",
    ),
    (
        "experiment run kappa -0.1",
        lambda f: experiment(
            "run",
            "--mode",
            "headless",
            "--runs",
            f.directory / "runs",
            "--parameters",
            f.parameters("learner", kappa=-0.1),
        ),
        "kappa must be finite and > 0",
    ),
    (
        "experiment run control_rate",
        lambda f: experiment(
            "run",
            "--mode",
            "headless",
            "--runs",
            f.directory / "runs",
            "--parameters",
            f.parameters("simulator", control_rate="fast"),
        ),
        "control_rate must be a number",
    ),
    (
        "experiment run conditions file",
        lambda f: experiment(
            "run", "--mode", "headless", "--runs", f.directory / "runs", "--initial-conditions", f.csv
        ),
        "columns ['garbage']",
    ),
    (
        "teach critique range",
        lambda f: tool("lfd_critic", "teach", "critique", "1", "--bad", "0.8:later"),
        "is not START:END",
    ),
    (
        "teach draw parameters missing",
        lambda f: tool("lfd_critic", "teach", "draw", "1", "--parameters", f.directory / "missing.yaml"),
        "cannot read parameter file",
    ),
]


@pytest.fixture(scope="module")
def answers(tmp_path_factory: pytest.TempPathFactory) -> dict[str, subprocess.CompletedProcess]:
    """Every case run, four at a time."""
    files = Files(tmp_path_factory.mktemp("bad_input"))

    def run(case: tuple[str, Case, str]) -> tuple[str, subprocess.CompletedProcess]:
        name, command, _ = case
        try:
            return name, subprocess.run(command(files), cwd=REPO, capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired as expired:  # it took the bad input and went on
            return name, subprocess.CompletedProcess(expired.cmd, None, "", "still running after 60 s")

    with ThreadPoolExecutor(4) as pool:
        return dict(pool.map(run, CASES))


@pytest.mark.parametrize(
    ("name", "reason"), [(name, reason) for name, _, reason in CASES], ids=[name for name, _, _ in CASES]
)
def test_bad_input_is_one_line_and_a_failure(
    answers: dict[str, subprocess.CompletedProcess], name: str, reason: str
) -> None:
    answer = answers[name]
    output = answer.stdout + answer.stderr
    assert answer.returncode not in (0, None), output
    assert "Traceback" not in output, output
    said = [  # without the log and an argparse usage block: the one line of the error
        line
        for line in answer.stderr.splitlines()
        if line.strip() and not line.startswith((*_LOG_PREFIXES, "usage: ", " ")) and "episode/s" not in line
    ]
    assert len(said) == 1 and reason in said[0], output


def test_an_integer_is_taken_where_a_float_is_declared(node_processes: list, tmp_path: Path) -> None:
    """Issue 13: `control_rate: 25`, as a person writes it, killed the learner, the simulator and
    the teacher (InvalidParameterTypeException). The nodes start, with the parameter a double."""
    params = tmp_path / "integers.yaml"
    write_parameters(CONFIG, params, {"/**": {"control_rate": 25},
                                      "learner": {"memory_file": str(tmp_path / "memory.npz"), "kappa": 1}})
    names = {"learner": "lfd_learner", "simulator": "lfd_sim", "teacher": "lfd_sim"}
    for executable, package in names.items():
        node_processes.append(
            node_process(package, executable, log_dir=tmp_path, arguments=ros_arguments([params])).start()
        )
    with spinning_node("integers_test") as test_node:
        for executable in names:
            wanted = ["control_rate", "kappa"] if executable == "learner" else ["control_rate"]
            client = test_node.create_client(GetParameters, f"/{executable}/get_parameters")
            values = call_service(client, GetParameters.Request(names=wanted), TIMEOUT).values
            assert [(v.type, v.double_value) for v in values] == [
                (ParameterType.PARAMETER_DOUBLE, 25.0),
                (ParameterType.PARAMETER_DOUBLE, 1.0),
            ][: len(wanted)]
    for process in node_processes:
        process.check_running()

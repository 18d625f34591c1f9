"""Starting the graph's nodes as processes, the way `ros2 run` does, stopping them, and waiting
until they have found each other.

An executable is looked up through the ament index exactly as `ros2 run <package> <exe>` looks
it up: `<prefix of package>/lib/<package>/<exe>`.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

from ament_index_python.packages import get_package_prefix

from lfd_experiment.errors import LfdExperimentError

if TYPE_CHECKING:
    from rclpy.node import Node


class GraphError(LfdExperimentError, RuntimeError):
    """A node could not be found or started, or ended on its own."""


def executable_path(package: str, executable: str) -> Path:
    """The file `ros2 run package executable` would run.

    Raises:
        GraphError: the package is not in the ament index or has no such executable.
    """
    try:
        prefix = Path(get_package_prefix(package))
    except LookupError as error:
        raise GraphError(f"package {package!r} is not in the ament index: {error}") from None
    path = prefix / "lib" / package / executable
    if not os.access(path, os.X_OK):
        raise GraphError(f"{package} has no executable {executable!r} (looked for {path})")
    return path


def ros_arguments(
    params_files: Sequence[Path] = (),
    parameters: Mapping[str, object] | None = None,
    remaps: Mapping[str, str] | None = None,
    node_name: str | None = None,
    log_level: str | None = None,
) -> list[str]:
    """`--ros-args ...` for a node's command line.

    Parameters are given for node_name alone when it is set: rcl lets a node's own section in a
    parameter file win over a plain `-p name:=value`, but not over `-p node:name:=value`.
    """
    args = ["--ros-args"]
    for path in params_files:
        args += ["--params-file", str(path)]
    scope = f"{node_name}:" if node_name else ""
    for name, value in (parameters or {}).items():
        args += ["-p", f"{scope}{name}:={_parameter_text(value)}"]
    for source, target in (remaps or {}).items():
        args += ["-r", f"{source}:={target}"]
    if log_level:
        args += ["--log-level", log_level]
    return args


def _parameter_text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_parameter_text(item) for item in value) + "]"
    if isinstance(value, str):
        return f"'{value}'"
    return repr(value)


_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_libc = ctypes.CDLL(None, use_errno=True)


def _stop_with(parent: int) -> Callable[[], None]:
    """What a child runs before exec: SIGTERM (a node's clean stop) when its parent dies, by
    SIGKILL too, so that no node of a killed run goes on disturbing the next one on its domain.
    (The kernel sends it when the parent's thread that started the child ends: start nodes from
    a thread that outlives them, such as the main one.)"""
    def in_child() -> None:
        _libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent:  # the parent died before the prctl
            os.kill(os.getpid(), signal.SIGTERM)
    return in_child


@dataclass
class NodeProcess:
    """One running node, in a process group of its own so that stop() ends all of it, and which
    stops when the process that started it dies."""

    name: str
    command: list[str]
    env: dict[str, str] | None = None
    log_path: Path | None = None
    _process: subprocess.Popen[bytes] | None = field(default=None, init=False, repr=False)

    def start(self) -> NodeProcess:
        log: IO[bytes] | int = (open(self.log_path, "ab") if self.log_path  # noqa: SIM115
                                else subprocess.DEVNULL)
        try:
            self._process = subprocess.Popen(
                self.command,
                env=self.env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                preexec_fn=_stop_with(os.getpid()),
            )
        finally:
            if not isinstance(log, int):
                log.close()
        return self

    @property
    def pid(self) -> int:
        if self._process is None:
            raise GraphError(f"{self.name} was not started")
        return self._process.pid

    def poll(self) -> int | None:
        """The exit code if the process has ended, else None."""
        return None if self._process is None else self._process.poll()

    def check_running(self) -> None:
        code = self.poll()
        if code is not None:
            where = f"; its log is {self.log_path}" if self.log_path else ""
            raise GraphError(f"{self.name} ended with exit code {code}{where}")

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGINT (a node's clean shutdown), then SIGKILL for the whole group after timeout."""
        process = self._process
        if process is None:
            return None
        if process.poll() is None:
            _signal_group(process.pid, signal.SIGINT)
            try:
                process.wait(timeout)
            except subprocess.TimeoutExpired:
                _signal_group(process.pid, signal.SIGKILL)
                process.wait()
        _signal_group(process.pid, signal.SIGKILL)  # anything the node left in its group
        return process.returncode


def _signal_group(pid: int, sig: signal.Signals) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pid, sig)


def node_process(
    package: str,
    executable: str,
    *,
    arguments: Sequence[str] = (),
    env: Mapping[str, str] | None = None,
    log_dir: Path | None = None,
    name: str | None = None,
) -> NodeProcess:
    """A (not yet started) `ros2 run package executable arguments...`."""
    name = name or executable
    command = [str(executable_path(package, executable)), *arguments]
    log_path = log_dir / f"{name}.log" if log_dir else None
    return NodeProcess(name, command, dict(env) if env is not None else None, log_path)


# Which node publishes and which subscribes each topic of the graph (by node name).
ENDPOINTS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    "/odom": (frozenset({"simulator"}), frozenset({"teacher", "learner", "critic"})),
    "/ball": (frozenset({"simulator"}), frozenset({"teacher", "learner", "critic"})),
    "/cmd_vel": (frozenset({"teacher", "learner"}), frozenset({"simulator", "learner"})),
    "/lfd/episode": (frozenset({"simulator"}), frozenset({"teacher", "learner", "critic"})),
    "/lfd/decision": (frozenset({"learner"}), frozenset({"critic"})),
    "/lfd/critique": (frozenset({"critic"}), frozenset()),
    "/clock": (frozenset({"simulator"}), frozenset()),
}


def missing_endpoints(node: Node, expected: Mapping[str, tuple[Iterable[str], Iterable[str]]]) -> list[str]:
    """The expected endpoints the graph, as node sees it, does not have yet."""
    missing = []
    for topic, (publishers, subscribers) in expected.items():
        have = {info.node_name for info in node.get_publishers_info_by_topic(topic)}
        missing += [f"{name} publishing {topic}" for name in publishers if name not in have]
        have = {info.node_name for info in node.get_subscriptions_info_by_topic(topic)}
        missing += [f"{name} subscribing to {topic}" for name in subscribers if name not in have]
    return missing


def wait_for_endpoints(node: Node, expected: Mapping[str, tuple[Iterable[str], Iterable[str]]],
                       timeout: float, settle: float = 3.5) -> None:
    """Wait until the graph has every expected endpoint, then settle s more.

    In lockstep a message published before its reader matched is lost to that reader (volatile
    durability), so nothing may start before every pair has matched. Seeing an endpoint means
    its discovery announcement reached this node; the others receive the same announcements at
    about the same time, and settle is the margin for them to match.

    Raises:
        GraphError: some endpoint did not appear within timeout s.
    """
    deadline = time.monotonic() + timeout
    while missing := missing_endpoints(node, expected):
        if time.monotonic() > deadline:
            raise GraphError(f"the graph is incomplete after {timeout} s: no {', '.join(missing)}")
        time.sleep(0.05)
    time.sleep(settle)

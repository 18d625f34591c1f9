"""The graph over two hosts on one machine: a robot and a workstation made of Linux network
namespaces joined by a veth pair, each with an address of its own, for the tests and benchmarks
of the split graph (README, "On a robot").

    with two_hosts(domain_id, log_dir) as hosts:
        hosts.robot.start("lfd_sim", "simulator", arguments)   # runs in the robot's namespace
        probe = hosts.workstation.probe("ws_probe")            # a node of the caller's there
        with hosts.partition():                                # the link is down in the block
            ...

A host's processes see its namespace only: its loopback and its end of the link, the /sys of
its namespace, and a /dev/shm of its own (a directory of the machine's, bound over /dev/shm in
each of the host's processes). Fast DDS shares memory between the participants it takes for one
host's, telling hosts apart by their interfaces (their addresses, and MAC addresses read from
/sys): so it does within a host, as on a real machine, and never between the two hosts or with
other Fast DDS users of the machine. (With the machine's /dev/shm the two hosts' participants,
numbered alike in each namespace, shared its port files, and with the machine's /sys a node of
each host took the other's for one of its own host: either way the workstation's nodes missed
the robot's data now and then.) Each host has the ROS environment a user gives the two machines
(ros_environment).

A partition is the robot's end of the link set down (`tc netem` is not available here): what a
robot sees when its Wi-Fi drops. The kernel removes the robot's route over the link until the
link is up again, when it puts it back.

Everything started is stopped at the end of the block, failures included: the probes, each
node's process group, anything left in either namespace (`ip netns pids`, all of it started
here: the namespaces' names are unique to the block), and the namespaces, with the link. Needs
root (network namespaces) and `ip` (iproute2).
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import json
import multiprocessing
import os
import secrets
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from multiprocessing.managers import BaseManager
from pathlib import Path
from typing import Any, NamedTuple

from lfd_experiment.errors import LfdExperimentError
from lfd_experiment.graph import NodeProcess, executable_path, node_process, ros_arguments

NETNS_DIR = Path("/run/netns")  # where `ip netns` keeps the namespaces
SHM = Path("/dev/shm")
_CLONE_NEWNET, _CLONE_NEWNS = 0x40000000, 0x00020000
_MS_BIND, _MS_REC, _MS_SLAVE = 0x1000, 0x4000, 0x80000
_MNT_DETACH = 2
SUBNET = "10.215.0"  # private to the two namespaces: no other network can see it
STOP_TIMEOUT = 5.0  # s for a process to end after SIGINT
CARRIER_TIMEOUT = 10.0  # s for the link to be running once both ends are up
KEPT = ("episodes", "revisions", "commands", "odometry", "balls", "decisions")  # HostNode's topics


class HostsError(LfdExperimentError, RuntimeError):
    """The two hosts cannot be made or driven here (not root, no iproute2, no namespaces)."""


def unavailable() -> str | None:
    """Why two hosts cannot be made on this machine, or None if they can be tried."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "`ip` (iproute2) is not installed"
    return None


def ros_environment(domain_id: int, peer: str, discovery: str = "static_peers") -> dict[str, str]:
    """The ROS environment of a host whose peer (the other host) has the address peer.

    static_peers (what the README recommends): discovery within the host and with the peer by
    unicast, no multicast; subnet: Jazzy's default, multicast discovery on every link.
    """
    if discovery == "static_peers":
        return {"ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                "ROS_STATIC_PEERS": peer}
    if discovery == "subnet":
        return {"ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                "ROS_STATIC_PEERS": ""}
    raise ValueError(f"discovery must be 'static_peers' or 'subnet', got {discovery!r}")


def _ip(*args: str) -> str:
    result = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if result.returncode != 0:
        raise HostsError(f"`ip {' '.join(args)}` failed: {result.stderr.strip()}")
    return result.stdout


def _wait_running(hosts: Iterable[Host]) -> None:
    """Wait until each host's end of the link is running (operational state UP, as `ip` reads it).

    The kernel marks a link running a while after both its ends are set up (its link watch
    works deferred), and Fast DDS takes a participant's addresses from running interfaces only:
    a node started on the workstation half a second after the hosts were made had no address
    but its loopback, announced only that, and the robot's nodes never heard it.
    """
    deadline = time.monotonic() + CARRIER_TIMEOUT
    for host in hosts:
        while json.loads(_ip("-n", host.namespace, "-j", "link", "show", "dev", host.interface))[0][
                "operstate"] != "UP":
            if time.monotonic() > deadline:
                raise HostsError(f"the link of {host.name} is not running after {CARRIER_TIMEOUT} s")
            time.sleep(0.02)


@dataclass
class Host:
    """One host: a network namespace with its end of the link."""

    name: str
    namespace: str
    interface: str
    address: str
    environment: dict[str, str]
    log_dir: Path
    shm: Path  # the host's /dev/shm
    processes: list[NodeProcess] = field(default_factory=list)
    _probes: list[tuple[BaseManager, HostNode]] = field(default_factory=list)

    def command(self, argv: Sequence[str]) -> list[str]:
        """argv run on this host (`ip netns exec` gives the process a mount namespace of its own,
        where the bind mount stays)."""
        return ["ip", "netns", "exec", self.namespace, "sh", "-c", 'mount --bind "$0" /dev/shm && exec "$@"',
                str(self.shm), *argv]

    def env(self) -> dict[str, str]:
        return {**os.environ, **self.environment}

    def start(self, package: str, executable: str, arguments: Sequence[str] = (),
              name: str | None = None) -> NodeProcess:
        """`ros2 run package executable arguments...` on this host, stopped at the end."""
        process = node_process(package, executable, arguments=arguments, env=self.env(),
                               log_dir=self.log_dir, name=name)
        process = dataclasses.replace(process, command=self.command(process.command))
        self.processes.append(process.start())
        return process

    def run(self, package: str, executable: str, *arguments: str,
            timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
        """A tool (`teach ...`) on this host, to its end."""
        command = self.command([str(executable_path(package, executable)), *arguments])
        return subprocess.run(command, env=self.env(), capture_output=True, text=True,
                              timeout=timeout, stdin=subprocess.DEVNULL)

    def probe(self, name: str, kept: Iterable[str] = KEPT) -> HostNode:
        """A node of the caller's on this host (HostNode, keeping the topics of kept), in a
        process of its own there."""
        manager = _ProbeManager(ctx=multiprocessing.get_context("spawn"))
        manager.start(_enter_host, (self.namespace, self.shm, self.environment))
        try:
            probe = manager.HostNode(name, tuple(kept))  # type: ignore[attr-defined]
        except BaseException:
            manager.shutdown()
            raise
        self._probes.append((manager, probe))
        return probe

    def stop(self) -> None:
        """Stop the probes and every process started on this host, then anything left in its
        namespace."""
        for manager, probe in self._probes:
            with contextlib.suppress(Exception):  # a probe that failed is ended all the same
                probe.close()
            manager.shutdown()
        self._probes.clear()
        for process in reversed(self.processes):
            process.stop(STOP_TIMEOUT)
        self.processes.clear()
        deadline = time.monotonic() + STOP_TIMEOUT
        while pids := _namespace_pids(self.namespace):
            for pid in pids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            if time.monotonic() > deadline:
                raise HostsError(f"processes {pids} in {self.namespace} do not end")
            time.sleep(0.05)


def _namespace_pids(namespace: str) -> list[int]:
    result = subprocess.run(["ip", "netns", "pids", namespace], capture_output=True, text=True,
                            timeout=30)
    return [int(pid) for pid in result.stdout.split()] if result.returncode == 0 else []


# Where the graph's nodes run on a robot (README, "On a robot"): node -> (host, package).
PLACEMENT = {"simulator": ("robot", "lfd_sim"), "learner": ("robot", "lfd_learner"),
             "critic": ("workstation", "lfd_critic"), "recorder": ("workstation", "lfd_bag"),
             "page": ("workstation", "lfd_critic")}
# Who publishes and who subscribes each topic that crosses the link, by node name.
SPLIT_ENDPOINTS = {
    "/odom": ({"simulator"}, {"learner", "critic", "recorder"}),
    "/ball": ({"simulator"}, {"learner", "critic", "recorder"}),
    "/cmd_vel": ({"learner"}, {"simulator", "recorder"}),
    "/lfd/episode": ({"simulator"}, {"learner", "critic", "recorder"}),
    "/lfd/decision": ({"learner"}, {"critic", "recorder"}),
    "/lfd/memory": ({"learner"}, {"recorder"}),
}


class Link(NamedTuple):
    """When the link went down and came up again: monotonic and wall-clock (system) times."""

    down_monotonic_ns: int
    down_wall_ns: int
    up_monotonic_ns: int
    up_wall_ns: int


@dataclass
class TwoHosts:
    robot: Host
    workstation: Host

    def set_link(self, up: bool) -> tuple[int, int]:
        """Bring the robot's end of the link down, or up and wait until it runs again; the
        monotonic and wall times of the change (for up, before the wait: the link may carry
        messages before `ip` shows it running)."""
        _ip("-n", self.robot.namespace, "link", "set", self.robot.interface, "up" if up else "down")
        changed = time.monotonic_ns(), time.time_ns()
        if up:
            _wait_running((self.robot, self.workstation))
        return changed

    @contextlib.contextmanager
    def partition(self) -> Iterator[list[Link]]:
        """The link is down inside the block; afterwards the list holds its Link times."""
        times: list[Link] = []
        down = self.set_link(False)
        try:
            yield times
        finally:
            times.append(Link(*down, *self.set_link(True)))


def start_node(hosts: TwoHosts, name: str, params_files: Sequence[Path],
               parameters: Mapping[str, object], host: str | None = None) -> NodeProcess:
    """One of the graph's nodes on its host of PLACEMENT (or on host)."""
    place, package = PLACEMENT[name]
    arguments = ros_arguments(params_files, parameters, node_name=name)
    return getattr(hosts, host or place).start(package, name, arguments)


@contextlib.contextmanager
def two_hosts(domain_id: int, log_dir: Path, discovery: str = "static_peers") -> Iterator[TwoHosts]:
    """A robot (address SUBNET.1) and a workstation (SUBNET.2) joined by a link, for the block.

    Raises:
        HostsError: the namespaces or the link cannot be made (the reason from `ip`).
    """
    if reason := unavailable():
        raise HostsError(reason)
    token = secrets.token_hex(3)
    names = {"robot": (f"lfd-{token}-robot", f"lfd{token}r", f"{SUBNET}.1"),
             "workstation": (f"lfd-{token}-workstation", f"lfd{token}w", f"{SUBNET}.2")}
    peers = {"robot": f"{SUBNET}.2", "workstation": f"{SUBNET}.1"}
    hosts = {name: Host(name, namespace, interface, address,
                        ros_environment(domain_id, peers[name], discovery), log_dir, SHM / namespace)
             for name, (namespace, interface, address) in names.items()}
    created: list[str] = []
    try:
        for host in hosts.values():
            _ip("netns", "add", host.namespace)
            created.append(host.namespace)
            host.shm.mkdir(mode=0o1777)
        robot, workstation = hosts["robot"], hosts["workstation"]
        _ip("link", "add", robot.interface, "netns", robot.namespace, "type", "veth",
            "peer", "name", workstation.interface, "netns", workstation.namespace)
        for host in hosts.values():
            _ip("-n", host.namespace, "address", "add", f"{host.address}/24", "dev", host.interface)
            _ip("-n", host.namespace, "link", "set", "lo", "up")
            _ip("-n", host.namespace, "link", "set", host.interface, "up")
        _wait_running(hosts.values())
        yield TwoHosts(robot, workstation)
    finally:
        try:
            for host in reversed(hosts.values()):
                if host.namespace in created:
                    host.stop()
        finally:
            for host in hosts.values():
                shutil.rmtree(host.shm, ignore_errors=True)
            for namespace in reversed(created):
                _ip("netns", "delete", namespace)


# A node of the caller's on a host ---------------------------------------------------------

def _enter_host(namespace: str, shm: Path, environment: Mapping[str, str]) -> None:
    """Move this (still single-threaded) process onto the host, before any DDS socket or shared
    memory, as Host.command does: its network namespace, and a mount namespace with the host's
    /sys (as `ip netns exec` mounts it) and /dev/shm."""
    libc = ctypes.CDLL(None, use_errno=True)

    def check(result: int, what: str) -> None:
        if result != 0:
            error = ctypes.get_errno()
            raise OSError(error, f"cannot {what}: {os.strerror(error)}")

    fd = os.open(NETNS_DIR / namespace, os.O_RDONLY)
    try:
        check(libc.setns(fd, _CLONE_NEWNET), f"enter the network namespace {namespace}")
    finally:
        os.close(fd)
    check(libc.unshare(_CLONE_NEWNS), "make a mount namespace")
    check(libc.mount(None, b"/", None, _MS_REC | _MS_SLAVE, None), "make the mounts private")
    check(libc.umount2(b"/sys", _MNT_DETACH), "unmount the machine's /sys")
    check(libc.mount(b"sysfs", b"/sys", b"sysfs", 0, None), "mount the namespace's /sys")
    check(libc.mount(bytes(shm), bytes(SHM), None, _MS_BIND, None), f"bind {shm} over {SHM}")
    os.environ.update(environment)


class EpisodeSeen(NamedTuple):
    event: int
    episode_id: int
    phase: str
    outcome: int
    steps: int
    start_ns: int
    end_ns: int
    received_ns: int  # time.monotonic_ns(): the machine's clock, shared by the namespaces


class CommandSeen(NamedTuple):
    stamp_ns: int
    v: float
    omega: float
    received_ns: int


class StampSeen(NamedTuple):
    stamp_ns: int
    received_ns: int


class DecisionSeen(NamedTuple):
    episode_id: int
    step: int
    stamp_ns: int
    datapoints: tuple[int, ...]  # the datapoint used, per lookup group
    received_ns: int


class Answer(NamedTuple):
    success: bool
    message: str
    seconds: float  # from the call to the answer


class HostNode:
    """A node in a Context of its own, spun in a thread, on the host it was made on (Host.probe):
    it keeps what it receives of the graph's topics there (reliably, all of it) and calls the
    graph's services; everything it returns is plain values, across processes.

    Topics kept (those of kept, by the name of what seen() returns): lfd/episode (episodes),
    lfd/memory (revisions), cmd_vel (TwistStamped: commands), odom (odometry), ball (balls),
    lfd/decision (decisions), each with the monotonic time it arrived. (A Python node takes in a
    few thousand messages a second on a quiet machine: at 250 Hz a node that keeps them all
    falls behind on a loaded one, and hears an episode's END late.)
    """

    def __init__(self, name: str, kept: Iterable[str] = KEPT) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from lfd_learner.messages import to_ns
        from lfd_learner.nodes import EVENT_QOS, STATUS_QOS
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from lfd_msgs.msg import Decision, EpisodeEvent, MemoryStatus

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self._clients: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.episodes: list[EpisodeSeen] = []
        self.revisions: list[tuple[int, int]] = []  # (revision, received_ns)
        self.commands: list[CommandSeen] = []
        self.odometry: list[StampSeen] = []
        self.balls: list[StampSeen] = []
        self.decisions: list[DecisionSeen] = []
        every = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)

        def keep(into: list, convert: Any) -> Any:
            def callback(msg: Any) -> None:
                seen = convert(msg, time.monotonic_ns())
                with self._lock:
                    into.append(seen)
            return callback

        topics = {
            "episodes": (EpisodeEvent, "lfd/episode", EVENT_QOS, lambda m, t: EpisodeSeen(
                m.event, m.episode_id, m.phase, m.outcome, m.steps, to_ns(m.start_stamp),
                to_ns(m.end_stamp), t)),
            "revisions": (MemoryStatus, "lfd/memory", STATUS_QOS, lambda m, t: (m.revision, t)),
            "commands": (TwistStamped, "cmd_vel", every, lambda m, t: CommandSeen(
                to_ns(m.header.stamp), m.twist.linear.x, m.twist.angular.z, t)),
            "odometry": (Odometry, "odom", every, lambda m, t: StampSeen(to_ns(m.header.stamp), t)),
            "balls": (PoseStamped, "ball", every, lambda m, t: StampSeen(to_ns(m.header.stamp), t)),
            "decisions": (Decision, "lfd/decision", every, lambda m, t: DecisionSeen(
                m.episode_id, m.step, to_ns(m.header.stamp), tuple(m.datapoint), t)),
        }
        if unknown := set(kept) - set(topics):
            raise ValueError(f"no such topic to keep: {sorted(unknown)}")
        for what in kept:
            message_type, topic, qos, convert = topics[what]
            self.node.create_subscription(message_type, topic, keep(getattr(self, what), convert), qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        from rclpy.impl.implementation_singleton import rclpy_implementation

        # close() shuts the executor down under a spin that may still be using its handles
        with contextlib.suppress(ExternalShutdownException, rclpy_implementation.InvalidHandle):
            self.executor.spin()

    def seen(self, what: str) -> list:
        """A copy of what was kept of one topic: episodes, revisions, commands, odometry, balls
        or decisions."""
        with self._lock:
            return list(getattr(self, what))

    def clear(self, what: str) -> None:
        with self._lock:
            getattr(self, what).clear()

    def end_of(self, episode_id: int, timeout: float) -> EpisodeSeen | None:
        """The END event of the episode, waiting up to timeout s for it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                for seen in self.episodes:
                    if seen.episode_id == episode_id and seen.event == 1:  # EpisodeEvent.END
                        return seen
            time.sleep(0.01)
        return None

    def endpoints(self, topic: str) -> tuple[list[str], list[str]]:
        """The names of the nodes publishing and subscribing the topic, as this host sees them."""
        return ([info.node_name for info in self.node.get_publishers_info_by_topic(topic)],
                [info.node_name for info in self.node.get_subscriptions_info_by_topic(topic)])

    def wait_for_endpoints(self, expected: Mapping[str, tuple[Iterable[str], Iterable[str]]],
                           timeout: float) -> None:
        """graph.wait_for_endpoints, as this host sees the graph."""
        from lfd_experiment.graph import wait_for_endpoints

        wait_for_endpoints(self.node, expected, timeout)

    def reset(self, phase: str, set_name: str, index: int, timeout: float) -> tuple[bool, str, int]:
        """/simulator/reset: (success, message, episode id)."""
        from lfd_msgs.srv import Reset

        response = self._call(Reset, "/simulator/reset",
                              Reset.Request(phase=phase, set=set_name, index=index), timeout)
        return response.success, response.message, response.episode_id

    def critique(self, episode_id: int, ranges: Sequence[tuple[float, float, float]],
                 timeout: float) -> Answer:
        """/critic/critique of labelled (start, end, g) ranges, timed from call to answer."""
        from lfd_msgs.msg import CritiqueRange
        from lfd_msgs.srv import Critique

        request = Critique.Request(episode_id=episode_id, source="human",
                                   ranges=[CritiqueRange(start=a, end=b, g=g) for a, b, g in ranges])
        start = time.monotonic()
        response = self._call(Critique, "/critic/critique", request, timeout)
        return Answer(response.success, response.message, time.monotonic() - start)

    def enable(self, node: str, enabled: bool, timeout: float) -> Answer:
        """The node's ~/enable (a controller: /learner, /teacher), timed from call to answer."""
        from std_srvs.srv import SetBool

        start = time.monotonic()
        response = self._call(SetBool, f"{node}/enable", SetBool.Request(data=enabled), timeout)
        return Answer(response.success, response.message, time.monotonic() - start)

    def critic_episode(self, episode_id: int, timeout: float) -> tuple[str, list[DecisionSeen]]:
        """/critic/get_episode: "" and the learner's decisions as the critic holds them, or why
        it has no complete record of the episode and no decisions."""
        from lfd_learner.messages import to_ns

        from lfd_msgs.srv import GetEpisode

        response = self._call(GetEpisode, "/critic/get_episode", GetEpisode.Request(episode_id=episode_id),
                              timeout)
        if not response.success:
            return response.message, []
        return "", [DecisionSeen(d.episode_id, d.step, to_ns(d.header.stamp), tuple(d.datapoint), 0)
                    for d in response.decisions]

    def http(self, method: str, url: str, body: Any = None, timeout: float = 60.0) -> tuple[int, Any, float]:
        """A JSON request from this host (the critique page's interface): the status, the decoded
        answer and the seconds it took."""
        import json
        import urllib.error
        import urllib.request

        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(url, data=data, method=method,
                                         headers={"Content-Type": "application/json"})
        start = time.monotonic()
        try:
            with urllib.request.urlopen(request, timeout=timeout) as response:
                return response.status, json.loads(response.read()), time.monotonic() - start
        except urllib.error.HTTPError as error:
            return error.code, json.loads(error.read() or b"null"), time.monotonic() - start

    def _call(self, service_type: type, name: str, request: Any, timeout: float) -> Any:
        """The answer; one client per service, kept, so that only the first call waits for the
        service to be discovered."""
        if name not in self._clients:
            self._clients[name] = self.node.create_client(service_type, name)
        client = self._clients[name]
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"{name} is not available after {timeout} s")
        answered = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: answered.set())
        if not answered.wait(timeout):
            client.remove_pending_request(future)
            raise TimeoutError(f"{name} did not answer within {timeout} s")
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self._thread.join(timeout=10)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


class _ProbeManager(BaseManager):
    pass


_ProbeManager.register("HostNode", HostNode)

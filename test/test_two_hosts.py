"""The graph split over two hosts, as on a real robot: the robot runs the simulator (in real
time, as a base driver) and the learner; the workstation runs the critic, the recorder, the
critique page and the teacher's `teach` tool. The hosts are Linux network namespaces joined by a veth pair
(lfd_experiment/hosts.py), each host with the ROS environment the README gives it ("On a
robot"); a partition is the link set down for a few seconds.

A node of the test on each host (HostNode) keeps what it receives there: the robot's one sees
what the robot's publishers sent without crossing the link. Everything runs on the machine's
clock, which the namespaces share, so times taken on the two hosts compare.

Needs root and iproute2; elsewhere the tests are skipped with the reason, except under CI=true,
where they fail.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from lfd_bag.bag_reader import read_messages
from lfd_critic.critique_log import read_log
from lfd_experiment.graph import NodeProcess
from lfd_experiment.headless import demonstrated_memory
from lfd_experiment.hosts import (
    SPLIT_ENDPOINTS,
    DecisionSeen,
    EpisodeSeen,
    HostNode,
    HostsError,
    TwoHosts,
    start_node,
    two_hosts,
    unavailable,
)
from lfd_learner.memory import Memory
from lfd_learner.memory_file import load_memory, save_memory
from lfd_learner.messages import to_ns
from ros_helpers import wait_for

from lfd_msgs.msg import EpisodeEvent
from lfd_sim import initial_conditions

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
CONDITIONS = REPO / "config" / "initial_conditions.csv"
TIMEOUT = 60.0  # s for anything over DDS: six processes on two shared cores
DT_NS = 40_000_000  # config/lfd.yaml: control_rate 25 Hz
LEARNER_TIMEOUT = 5.0  # s, the critic's learner_timeout in config/lfd.yaml
PARTITION = LEARNER_TIMEOUT + 2.0  # s: long enough for a critique to time out inside it
COMPLETION = 3.0  # s for the critic to take in an episode's last messages after its END
RESENT = 5.0  # s after the link returns: Fast DDS's reliable writers' heartbeat period is 3 s
PAGE = "http://127.0.0.1:8080"  # the critique page, on the workstation (config/lfd.yaml)
ROBOT_TOPICS = tuple(SPLIT_ENDPOINTS)


def unable(reason: str) -> None:
    if os.environ.get("CI") == "true":
        pytest.fail(f"the two-host tests must run in CI, but cannot here: {reason}")
    pytest.skip(f"two hosts cannot be made here: {reason}")


@dataclass
class Bed:
    hosts: TwoHosts
    robot: HostNode  # the test's node on the robot
    workstation: HostNode  # and on the workstation
    nodes: dict[str, NodeProcess]
    directory: Path
    memory_file: Path
    log_file: Path
    bag: Path

    def start(self, name: str, **parameters: object) -> None:
        self.nodes[name] = start_node(self.hosts, name, [PARAMETERS], parameters)

    def start_learner(self) -> None:
        self.start("learner", memory_file=str(self.memory_file), stamped_cmd=True)

    def start_episode(self, index: int) -> int:
        """Start a critique episode of I_critiq from the workstation; its id once it runs."""
        success, message, episode_id = self.workstation.reset("critique", "critiq", index, TIMEOUT)
        assert success, message
        return episode_id

    def drive(self, index: int) -> EpisodeSeen:
        """A whole critique episode, ended as the workstation sees it."""
        episode_id = self.start_episode(index)
        end = self.workstation.end_of(episode_id, TIMEOUT)
        assert end is not None, f"episode {episode_id} did not end on the workstation"
        return end

    def complete_episode(self, *indices: int,
                         recorded: bool = False) -> tuple[EpisodeSeen, list[DecisionSeen]]:
        """The first critique episode of those of indices of which the critic holds every state
        and a decision of the learner for every step (and, if recorded, the bag too), and its
        decisions as the critic has them. An episode can have holes: a node just started or
        discovered again can miss an episode's first messages, and under load the learner skips
        a step whose inputs went stale; the critic takes an episode with decisions missing as
        complete once it has waited decision_wait for them."""
        why = "no episodes"
        for index in indices:
            end = self.drive(index)
            decisions = wait_for(lambda end=end: self.decisions_held(end)[1], COMPLETION)
            why = "" if decisions else self.decisions_held(end)[0]
            if decisions and recorded:
                steps = {m.message.step for m in self.recorded(end.end_ns)
                         if m.topic == "/lfd/decision" and m.message.episode_id == end.episode_id}
                if not {d.step for d in decisions} <= steps:
                    why = f"episode {end.episode_id} is not all in the bag"
            if not why:
                return end, decisions
        raise AssertionError(f"no complete episode among I_critiq {indices}: {why}")

    def decisions_held(self, end: EpisodeSeen) -> tuple[str, list[DecisionSeen]]:
        """The critic's decisions of the episode, if it holds one for every step; else why not."""
        why, decisions = self.workstation.critic_episode(end.episode_id, TIMEOUT)
        if not why and len(decisions) < end.steps:
            why = f"episode {end.episode_id}: the critic holds {len(decisions)} of its {end.steps} decisions"
        return why, decisions if not why else []

    def teach(self, *arguments: str) -> tuple[int, str, str]:
        result = self.hosts.workstation.run("lfd_critic", "teach", *arguments)
        return result.returncode, result.stdout, result.stderr

    def check_running(self) -> None:
        for process in self.nodes.values():
            process.check_running()

    def recorded(self, until_ns: int) -> list:
        """The bag's messages on the robot's topics, read while it is being written, once it
        holds every one sent up to until_ns: its odometry runs a second past (the simulator
        publishes odometry between episodes too; the recorder flushes every 0.5 s)."""
        def complete() -> list | None:
            messages = list(read_messages(self.bag, ROBOT_TOPICS))
            newest = max((to_ns(m.message.header.stamp) for m in messages if m.topic == "/odom"), default=0)
            return messages if newest >= until_ns + 1_000_000_000 else None

        messages = wait_for(complete, TIMEOUT, interval=0.2)
        assert messages is not None, f"the bag has no odometry up to {until_ns}"
        return messages


@pytest.fixture(scope="module")
def bed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Bed]:
    if reason := unavailable():
        unable(reason)
    directory = tmp_path_factory.mktemp("two_hosts")
    with contextlib.ExitStack() as stack:
        try:
            hosts = stack.enter_context(two_hosts(int(os.environ["ROS_DOMAIN_ID"]), directory))
        except HostsError as error:
            unable(str(error))
        bed = Bed(hosts, hosts.robot.probe("robot_probe"), hosts.workstation.probe("workstation_probe"),
                  {}, directory, directory / "memory.npz", directory / "critiques.jsonl", directory / "bag")
        save_memory(demonstrated_memory(PARAMETERS, initial_conditions.load(CONDITIONS)["train"][:40]),
                    bed.memory_file)
        bed.start("simulator", stamped_cmd=True, initial_conditions=str(CONDITIONS))
        bed.start_learner()
        bed.start("critic", critique_log=str(bed.log_file), episode_dir=str(directory / "episodes"))
        bed.start("recorder", output=str(bed.bag))
        bed.start("page", world_parameters=str(PARAMETERS))
        bed.workstation.wait_for_endpoints(SPLIT_ENDPOINTS, TIMEOUT)
        bed.check_running()
        yield bed


RUNNING_CHECK = """
import fcntl, socket, struct, sys
with socket.socket() as s:
    request = struct.pack("16sH", sys.argv[1].encode(), 0)
    flags = struct.unpack("16sH", fcntl.ioctl(s.fileno(), 0x8913, request))[1]  # SIOCGIFFLAGS
print("running" if flags & 0x40 else "not running")  # IFF_RUNNING
"""


def running(hosts: TwoHosts) -> dict[str, str]:
    """Each host's end of the link as a process on the host sees it: running or not (the flag
    getifaddrs gives, by which Fast DDS takes an interface's address or leaves it out)."""
    return {host.name: subprocess.run(host.command([sys.executable, "-c", RUNNING_CHECK, host.interface]),
                                      capture_output=True, text=True, check=True).stdout.strip()
            for host in (hosts.robot, hosts.workstation)}


def test_the_link_runs_when_the_hosts_are_made_and_when_a_partition_ends(tmp_path: Path) -> None:
    """A node started on a host has the host's address from the start: the kernel marks a link
    running a while after its ends are set up, and Fast DDS leaves out the address of a link
    not running (a workstation node started too soon had only its loopback, and the robot's
    nodes never heard it)."""
    if reason := unavailable():
        unable(reason)
    with two_hosts(int(os.environ["ROS_DOMAIN_ID"]), tmp_path) as hosts:
        assert running(hosts) == {"robot": "running", "workstation": "running"}
        with hosts.partition():
            assert running(hosts)["robot"] == "not running"
        assert running(hosts) == {"robot": "running", "workstation": "running"}


def test_across_the_link_the_recorder_records_every_message_the_robot_sent(bed: Bed) -> None:
    """A steady run of three episodes: the bag on the workstation holds exactly what the robot's
    publishers sent, as the node of the test next to them received it; and that is what the
    publishers count themselves: a state per step and the start state (the simulator's steps in
    its END event), decisions numbered from 0 by the learner."""
    ends = [bed.drive(index) for index in (6, 14, 11)]
    first, last = ends[0].start_ns, ends[-1].end_ns
    ids = {end.episode_id for end in ends}
    for end in ends:
        assert bed.robot.end_of(end.episode_id, TIMEOUT) is not None
    messages = bed.recorded(last)

    def in_window(stamps: list[int]) -> Counter:
        return Counter(stamp for stamp in stamps if first <= stamp <= last)

    def stamps_recorded(topic: str) -> list[int]:
        return [to_ns(m.message.header.stamp) for m in messages if m.topic == topic]

    sent = {"/odom": in_window([s.stamp_ns for s in bed.robot.seen("odometry")]),
            "/ball": in_window([s.stamp_ns for s in bed.robot.seen("balls")]),
            "/cmd_vel": in_window([c.stamp_ns for c in bed.robot.seen("commands")])}
    for topic, counts in sent.items():
        assert in_window(stamps_recorded(topic)) == counts, topic
    for end in ends:
        states = [s for s in sent["/odom"] if end.start_ns <= s <= end.end_ns]
        assert len(states) == end.steps + 1, "the robot did not publish a state per step"

    decisions = Counter((d.episode_id, d.step) for d in bed.robot.seen("decisions") if d.episode_id in ids)
    assert Counter((m.message.episode_id, m.message.step) for m in messages
                   if m.topic == "/lfd/decision" and m.message.episode_id in ids) == decisions
    for end in ends:  # numbered by the learner from 0 (a step skipped as stale takes no number)
        steps = sorted(step for episode_id, step in decisions if episode_id == end.episode_id)
        assert steps == list(range(len(steps))) and steps
    events = Counter((e.event, e.episode_id) for e in bed.robot.seen("episodes") if e.episode_id in ids)
    assert Counter((m.message.event, m.message.episode_id) for m in messages
                   if m.topic == "/lfd/episode" and m.message.episode_id in ids) == events
    assert sum(events.values()) == 2 * len(ends)
    print(f"\nrecorded across the link: {sum(sent['/odom'].values())} odometry, {sum(decisions.values())} "
          f"decisions, {sum(sent['/cmd_vel'].values())} commands, all of them")


def used(episode: EpisodeSeen, decisions: list[DecisionSeen], start: float,
         end: float) -> set[tuple[int, int]]:
    """The (datapoint, group) pairs the learner used at the steps of [start, end) s."""
    return {(datapoint, group) for d in decisions if start * 1e9 <= d.stamp_ns - episode.start_ns < end * 1e9
            for group, datapoint in enumerate(d.datapoints)}


def changed(before: Memory, after: Memory) -> set[tuple[int, int]]:
    return {(int(j), int(g)) for j, g in np.argwhere(after.m != before.m)}


def test_a_critique_on_the_workstation_changes_the_memory_on_the_robot(bed: Bed) -> None:
    episode, decisions = bed.complete_episode(17, 14, 6)
    code, listing, error = bed.teach("episodes", "-n", "100")
    assert code == 0, error
    line = next(line for line in listing.splitlines() if line.split()[:1] == [str(episode.episode_id)])
    assert line.split()[1] == "critique" and line.split()[2].startswith("critiq/")
    status, listed, _ = bed.workstation.http("GET", f"{PAGE}/api/episodes")
    assert status == 200 and {"id": episode.episode_id, "phase": "critique", "steps": episode.steps}.items() \
        <= next(e for e in listed if e["id"] == episode.episode_id).items()
    before = load_memory(bed.memory_file)
    logged = len(read_log(bed.log_file))

    code, applied, error = bed.teach("critique", str(episode.episode_id), "--bad", "0.4:1.0")
    assert code == 0, error
    assert applied.startswith(f"applied to episode {episode.episode_id}")
    after = load_memory(bed.memory_file)
    assert after.revision == before.revision + 1
    assert changed(before, after) == used(episode, decisions, 0.4, 1.0)
    assert len(read_log(bed.log_file)) == logged + 1


def test_a_partition_keeps_the_robot_driving_refuses_critique_cleanly_and_heals(bed: Bed) -> None:
    """The link goes down for PARTITION s during an episode, then up again.

    The robot drives on (its learner is next to its inputs), at its control rate. A request to
    disable the learner and a critique sent from the critique page meanwhile fail, the critique
    within the critic's learner_timeout with the reason, and neither is carried out when the link
    returns (DDS would deliver the requests then: the learner's request_lifespan drops them).
    Afterwards, with no node restarted, the graph is whole again: the learner drives; the same
    critique succeeds, once; the episode run during the partition is listed; the bag stays
    readable and shows the gap."""
    critiqued, _ = bed.complete_episode(6, 14, 11)
    before = load_memory(bed.memory_file)
    logged = len(read_log(bed.log_file))
    ranges = [(0.2, 0.6, 0.0)]
    assert bed.workstation.enable("/learner", True, TIMEOUT).success  # the client, matched before

    episode_id = bed.start_episode(1)  # times out after 6 s: the partition falls inside it
    with bed.hosts.partition() as link:
        down = time.monotonic()
        with pytest.raises(TimeoutError):
            bed.workstation.enable("/learner", False, 1.0)
        status, refused, seconds = bed.workstation.http("POST", f"{PAGE}/api/critique", {
            "episode_id": critiqued.episode_id, "source": "human",
            "ranges": [{"start": a, "end": b, "g": g} for a, b, g in ranges]})
        assert status == 409, (status, refused)
        assert f"did not answer /learner/apply_critique within {LEARNER_TIMEOUT:g} s" in refused["error"]
        assert seconds < LEARNER_TIMEOUT + 2.0, "the refusal took longer than the timeout"
        time.sleep(max(0.0, PARTITION - (time.monotonic() - down)))
    (link,) = link

    end = bed.robot.end_of(episode_id, TIMEOUT)
    assert end is not None and end.outcome != EpisodeEvent.OUTCOME_ABORTED
    driven = [d for d in bed.robot.seen("decisions") if d.episode_id == episode_id]
    # (Not every step: on the loaded machine the learner skips one whose inputs went stale.)
    assert len(driven) >= 0.9 * end.steps, f"the robot drove {len(driven)} of {end.steps} steps"
    during = [d for d in driven if link.down_monotonic_ns < d.received_ns < link.up_monotonic_ns]
    assert len(during) >= 0.8 * min(PARTITION, 6.0) * 1e9 / DT_NS, "the robot stopped driving"

    # The graph heals: the workstation hears the robot again, and the episode run meanwhile.
    assert bed.workstation.end_of(episode_id, TIMEOUT) is not None
    healed = [s.received_ns for s in bed.workstation.seen("odometry") if s.received_ns > link.up_monotonic_ns]
    assert healed, "no odometry on the workstation after the link came back"
    bed.check_running()
    code, applied, error = bed.teach("critique", str(critiqued.episode_id), "--bad", "0.2:0.6")
    assert code == 0, error
    # Requests of one client arrive in order: had the refused one been applied late, it would
    # have been before this one.
    after = load_memory(bed.memory_file)
    assert after.revision == before.revision + 1, "the refused critique was applied when the link came back"
    assert len(read_log(bed.log_file)) == logged + 1
    code, listing, error = bed.teach("episodes", "-n", "100")
    assert code == 0 and any(line.split()[:1] == [str(episode_id)] for line in listing.splitlines()), error
    # A request the link lost is resent at its writer's next heartbeat after the link returns.
    time.sleep(max(0.0, RESENT - (time.monotonic_ns() - link.up_monotonic_ns) / 1e9))
    after_partition = bed.drive(3)
    assert [d for d in bed.robot.seen("decisions") if d.episode_id == after_partition.episode_id], \
        "the learner was disabled when the link came back"

    newest = max(s.stamp_ns for s in bed.workstation.seen("odometry"))
    messages = bed.recorded(newest)  # read while the recorder writes it
    received = sorted(m.log_time_ns for m in messages)
    gap_start = max(t for t in received if t < link.up_wall_ns)
    gap_end = min(t for t in received if t > gap_start)
    assert gap_start < link.down_wall_ns + 0.5e9, "the bag has robot messages received in the partition"
    assert gap_end >= link.up_wall_ns
    stamps = sorted(to_ns(m.message.header.stamp) for m in messages if m.topic == "/odom")
    lost = max(b - a for a, b in zip(stamps, stamps[1:], strict=False))
    print(f"\npartition of {(link.up_wall_ns - link.down_wall_ns) / 1e9:.1f} s: nothing recorded for "
          f"{(gap_end - gap_start) / 1e9:.1f} s; odometry lost for {lost / 1e9:.1f} s (keep last 100); "
          f"{len(during)} steps driven in it; critique refused after {seconds:.2f} s; "
          f"odometry back on the workstation {(min(healed) - link.up_monotonic_ns) / 1e9:.2f} s "
          "after the link came up")


def test_beyond_the_lease_the_hosts_forget_each_other_and_discover_each_other_again(bed: Bed) -> None:
    """A partition that outlasts Fast DDS's participant lease (20 s without a word from the
    other host): the workstation forgets the robot. When the link is back the hosts discover
    each other again from the static peers' announcements, with no node restarted: the critic
    reaches the learner, and an episode driven then (once every pair of nodes has matched again:
    the first can miss its first steps at one of them) is complete for the critic and recorded.

    (The ROS graph the workstation's running nodes see keeps the robot's endpoints without their
    node names afterwards, `_NODE_NAME_UNKNOWN_`, in rmw_fastrtps of Jazzy: the robot does not
    send its participants' node list again. Nothing here asks for names after the start; a tool
    started afterwards, like `teach`, sees them all.)"""
    earlier, _ = bed.complete_episode(9, 16, 7)
    with bed.hosts.partition() as link:
        assert wait_for(lambda: not bed.workstation.endpoints("/odom")[0], 2 * TIMEOUT), \
            "the workstation never forgot the robot"
    (link,) = link

    def back() -> list[int]:
        return [s.received_ns for s in bed.workstation.seen("odometry")
                if s.received_ns > link.up_monotonic_ns]

    assert wait_for(back, TIMEOUT), "the robot was not discovered again"
    rediscovered = (min(back()) - link.up_monotonic_ns) / 1e9
    bed.check_running()

    episode, _ = bed.complete_episode(20, 16, 7, 12, 27, recorded=True)
    complete = (time.monotonic_ns() - link.up_monotonic_ns) / 1e9
    for critiqued in (episode, earlier):
        code, applied, error = bed.teach("critique", str(critiqued.episode_id), "--bad", "0.2:0.6")
        assert code == 0, error
    print(f"\nforgotten after {(link.up_monotonic_ns - link.down_monotonic_ns) / 1e9:.1f} s down; odometry "
          f"back on the workstation {rediscovered:.2f} s after the link came up, a complete episode "
          f"{complete:.1f} s after")


def test_a_restarted_learner_comes_back_with_its_memory_and_the_workstation_sees_it(bed: Bed) -> None:
    """Killed (SIGKILL) and started again, with no other node restarted: it loads its last saved
    memory, and the workstation's tools take its episodes and critique them again, once the
    hosts' nodes have discovered it (a few seconds: its first episode can be incomplete)."""
    saved = load_memory(bed.memory_file)
    old = bed.nodes["learner"]
    os.kill(old.pid, signal.SIGKILL)
    old.stop()
    revisions = len(bed.workstation.seen("revisions"))
    started = time.monotonic()
    bed.start_learner()
    assert wait_for(lambda: len(bed.workstation.seen("revisions")) > revisions, TIMEOUT), \
        "the workstation never heard the new learner"
    assert bed.workstation.seen("revisions")[-1][0] == saved.revision

    episode, decisions = bed.complete_episode(12, 9, 16, 20, 7, 27)  # driven by the new learner
    seen_again = time.monotonic() - started
    code, applied, error = bed.teach("critique", str(episode.episode_id), "--bad", "0.4:1.0")
    assert code == 0, error
    after = load_memory(bed.memory_file)
    assert after.revision == saved.revision + 1
    assert changed(saved, after) == used(episode, decisions, 0.4, 1.0)
    bed.check_running()
    print(f"\nthe workstation had a complete episode of the new learner {seen_again:.1f} s after its start")


def test_when_the_simulator_dies_the_learner_stops_the_robot_within_two_control_periods(bed: Bed) -> None:
    """Its inputs lost, the learner sends zero commands. Judged on the robot, by the stamps of
    the learner's commands (its clock) against the last state's (the simulator's; one machine):
    the stop comes once the inputs are older than input_timeout (two control periods), within two
    periods after that, with SLACK for a timer late on the shared machine (as in
    test_learner_node)."""
    slack_ns = 300_000_000
    timeout_ns = 2 * DT_NS  # input_timeout's default
    episode_id = bed.start_episode(15)
    assert wait_for(lambda: len([d for d in bed.robot.seen("decisions") if d.episode_id == episode_id]) >= 25,
                    TIMEOUT), "the learner does not drive"
    simulator = bed.nodes.pop("simulator")
    os.kill(simulator.pid, signal.SIGKILL)
    simulator.stop()

    def stops() -> list:
        """The commands after the last state, not stamped as a state's: the learner's own."""
        states = {s.stamp_ns for s in bed.robot.seen("odometry")}
        return [c for c in bed.robot.seen("commands")
                if c.stamp_ns > max(states) and c.stamp_ns not in states]

    assert wait_for(lambda: len(stops()) >= 3, TIMEOUT), "no zero commands after the simulator died"
    last = max(s.stamp_ns for s in bed.robot.seen("odometry"))
    assert all((c.v, c.omega) == (0.0, 0.0) for c in stops())
    first = stops()[0].stamp_ns - last
    assert first > timeout_ns, "stopped while the inputs were fresh"
    assert first - timeout_ns <= 2 * DT_NS + slack_ns, f"first zero command {first / 1e6:.0f} ms late"
    print(f"\nfirst zero command {first / 1e6:.0f} ms after the last state "
          f"({first / DT_NS:.1f} control periods)")


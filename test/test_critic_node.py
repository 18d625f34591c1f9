"""The critic node over real DDS, with a node of the test standing in for the simulator and the
learner's decision trace: what it serves, that a burst loses nothing, and that a critique with
no learner to apply it (or a bad one) changes nothing."""

from __future__ import annotations

import math
import os
import signal
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from critic_records import DT_NS, decisions_at
from geometry_msgs.msg import PoseStamped
from lfd_experiment.graph import NodeProcess, node_process, ros_arguments
from lfd_learner.geometry import quaternion_from_yaw, yaw_from_quaternion
from lfd_learner.messages import decision_msg, to_ns, to_time
from lfd_learner.nodes import EVENT_QOS, RECORD_QOS
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile
from ros_helpers import call_service, spinning_node, wait_for

from lfd_msgs.msg import Critique as CritiqueMsg
from lfd_msgs.msg import CritiqueRange, Decision, EpisodeEvent
from lfd_msgs.msg import EpisodeRecord as EpisodeRecordMsg
from lfd_msgs.srv import ApplyCritique, Critique, GetEpisode, ListEpisodes

REPO = Path(__file__).resolve().parents[1]
TIMEOUT = 30.0  # s for anything over DDS: generous, the machine is shared
DEEP = QoSProfile(depth=5000)


@dataclass
class World:
    """The test's stand-in publishers of episodes, states and decisions."""

    node: Node
    events: object
    odom: object
    ball: object
    decisions: object

    def episode(self, episode_id: int, steps: int, phase: str = "critique", end: bool = True,
                decisions_after_end: bool = False) -> None:
        """START, K + 1 states (and K + 1 decisions in a phase the learner drives), END (before
        the decisions if decisions_after_end)."""
        start_ns = episode_id * 100_000_000_000
        stamps = [start_ns + k * DT_NS for k in range(steps + 1)]
        event = EpisodeEvent(event=EpisodeEvent.START, episode_id=episode_id, phase=phase,
                             start_stamp=to_time(start_ns))
        event.initial_condition.set, event.initial_condition.index = "critiq", episode_id
        self.events.publish(event)
        for k, stamp in enumerate(stamps):
            self.odom.publish(odometry(stamp, *robot_pose(k)))
            self.ball.publish(ball(stamp, *ball_position(k)))
        if end:
            event.event, event.outcome, event.steps = EpisodeEvent.END, EpisodeEvent.OUTCOME_SUCCESS, steps
            event.end_stamp = to_time(stamps[-1])
        if end and decisions_after_end:
            self.events.publish(event)
        if phase in ("critique", "test"):
            for step in decisions_at(stamps):
                self.decisions.publish(decision_msg(step, episode_id, 2))
        if end and not decisions_after_end:
            self.events.publish(event)


def robot_pose(k: int) -> tuple[float, float, float]:
    return 0.05 * k, 0.02 * k, 0.01 * k


def ball_position(k: int) -> tuple[float, float]:
    return 3.0 - 0.03 * k, 2.0 - 0.01 * k


def odometry(stamp_ns: int, x: float, y: float, theta: float) -> Odometry:
    msg = Odometry()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = to_time(stamp_ns), "odom", "base_link"
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_yaw(theta)
    return msg


def ball(stamp_ns: int, x: float, y: float) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp, msg.header.frame_id = to_time(stamp_ns), "odom"
    msg.pose.position.x, msg.pose.position.y = x, y
    return msg


@pytest.fixture
def log_path(tmp_path: Path) -> Path:
    return tmp_path / "critiques.jsonl"


def start_critic(node_processes: list, tmp_path: Path, log_path: Path, name: str = "critic") -> NodeProcess:
    """A critic with no learner to answer it (unless a test serves /nobody/apply_critique)."""
    parameters = {"critique_log": str(log_path), "learner_service": "/nobody/apply_critique",
                  "learner_timeout": 1.0, "episode_dir": str(tmp_path / "episodes")}
    arguments = ros_arguments([REPO / "config" / "lfd.yaml"], parameters, node_name="critic")
    process = node_process("lfd_critic", "critic", arguments=arguments, log_dir=tmp_path, name=name)
    node_processes.append(process.start())
    return process


@pytest.fixture
def world(node_processes: list, tmp_path: Path, log_path: Path) -> Iterator[World]:
    """A critic with no learner to answer it, and the publishers that feed it."""
    start_critic(node_processes, tmp_path, log_path)
    with spinning_node("critic_test") as node:
        world = World(node, node.create_publisher(EpisodeEvent, "lfd/episode", EVENT_QOS),
                      node.create_publisher(Odometry, "odom", DEEP),
                      node.create_publisher(PoseStamped, "ball", DEEP),
                      node.create_publisher(Decision, "lfd/decision", DEEP))
        publishers = (world.odom, world.ball, world.decisions)
        assert wait_for(lambda: all(p.get_subscription_count() for p in publishers), TIMEOUT), "no critic"
        node_processes[-1].check_running()
        yield world


def service(world: World, service_type: type, name: str, request: object) -> object:
    return call_service(world.node.create_client(service_type, f"/critic/{name}"), request, TIMEOUT)


def get_episode(world: World, episode_id: int) -> GetEpisode.Response:
    return service(world, GetEpisode, "get_episode", GetEpisode.Request(episode_id=episode_id))


def complete(world: World, episode_id: int) -> GetEpisode.Response | None:
    response = get_episode(world, episode_id)
    return response if response.success else None


def test_episodes_are_listed_and_served(world: World) -> None:
    world.episode(1, steps=10, phase="train")
    world.episode(2, steps=30)
    world.episode(3, steps=5, end=False)
    response = wait_for(lambda: complete(world, 2), TIMEOUT)
    assert response is not None, get_episode(world, 2).message
    assert response.episode.event == EpisodeEvent.END and response.episode.steps == 30
    poses = response.robot_path.poses
    assert [to_ns(p.header.stamp) for p in poses] == [2 * 100_000_000_000 + k * DT_NS for k in range(31)]
    robot = [(p.pose.position.x, p.pose.position.y, yaw_from_quaternion(
        p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w))
        for p in poses]
    assert np.allclose(robot, [robot_pose(k) for k in range(31)])
    balls = [(p.pose.position.x, p.pose.position.y) for p in response.ball_path.poses]
    assert np.allclose(balls, [ball_position(k) for k in range(31)])
    assert response.robot_path.header.frame_id == "odom"
    assert [d.step for d in response.decisions] == list(range(30))  # not the one on the last state
    assert [d.memory_revision for d in response.decisions] == [2] * 30
    assert len(response.g) == 30 and all(math.isnan(g) for g in response.g)

    assert wait_for(lambda: complete(world, 1), TIMEOUT).decisions == []
    listed = service(world, ListEpisodes, "list_episodes", ListEpisodes.Request()).episodes
    assert [(e.episode_id, e.event, e.phase) for e in listed] == [(1, EpisodeEvent.END, "train"),
                                                                   (2, EpisodeEvent.END, "critique"),
                                                                   (3, EpisodeEvent.START, "critique")]
    last = service(world, ListEpisodes, "list_episodes", ListEpisodes.Request(max_count=1)).episodes
    assert [e.episode_id for e in last] == [3]
    assert get_episode(world, 3).message == "episode 3 is still running"
    assert "episode 99 is not known" in get_episode(world, 99).message


def test_each_episode_is_published_as_its_record_once_complete(world: World) -> None:
    """lfd/episode_record: what get_episode answers, once for each critique execution
    (publish_phases), when it is complete; one whose END comes before its decisions, once they
    have come. A training episode is not published."""
    records: list[EpisodeRecordMsg] = []
    world.node.create_subscription(EpisodeRecordMsg, "lfd/episode_record", records.append, RECORD_QOS)
    world.episode(1, steps=10, phase="train")
    world.episode(2, steps=30)
    world.episode(3, steps=20, decisions_after_end=True)
    world.episode(4, steps=5, end=False)
    assert wait_for(lambda: len(records) >= 2, TIMEOUT), [r.episode.episode_id for r in records]
    assert complete(world, 1) is not None
    assert [r.episode.episode_id for r in records] == [2, 3]
    for record in records:
        served = get_episode(world, record.episode.episode_id)
        assert (record.episode, record.robot_path, record.ball_path, record.decisions) == \
            (served.episode, served.robot_path, served.ball_path, served.decisions)
    assert [len(r.decisions) for r in records] == [30, 20]
    assert [len(r.robot_path.poses) for r in records] == [31, 21]
    world.episode(4, steps=5)  # its END
    assert wait_for(lambda: len(records) == 3, TIMEOUT)
    assert records[-1].episode.episode_id == 4 and records[-1].episode.event == EpisodeEvent.END


def test_a_burst_of_episodes_loses_nothing(world: World) -> None:
    """Twenty episodes of 100 steps published as fast as the test can (about 6000 messages),
    faster than a lockstep run: every one is complete."""
    for episode_id in range(1, 21):
        world.episode(episode_id, steps=100)
    for episode_id in range(1, 21):
        response = wait_for(lambda episode_id=episode_id: complete(world, episode_id), TIMEOUT)
        assert response is not None, get_episode(world, episode_id).message
        assert len(response.robot_path.poses) == 101 and len(response.decisions) == 100


def critique(world: World, episode_id: int, *ranges: tuple[float, float, float]) -> Critique.Response:
    request = Critique.Request(episode_id=episode_id, source="test",
                               ranges=[CritiqueRange(start=a, end=b, g=g) for a, b, g in ranges])
    return service(world, Critique, "critique", request)


def test_a_critique_nobody_can_apply_changes_nothing(world: World, log_path: Path) -> None:
    world.episode(4, steps=30)
    world.episode(5, steps=10, end=False)
    assert wait_for(lambda: complete(world, 4), TIMEOUT)
    refusals = {
        "no learner answers /nobody/apply_critique": critique(world, 4, (0.2, 0.6, 0.0)),
        "episode 9 is not known": critique(world, 9, (0.2, 0.6, 0.0)),
        "episode 5 is still running": critique(world, 5, (0.0, 0.2, 0.0)),
        "start must be before end": critique(world, 4, (0.6, 0.2, 0.0)),
        "outside the episode": critique(world, 4, (0.2, 1.3, 0.0)),
        "overlap with different labels": critique(world, 4, (0.0, 0.5, 0.0), (0.4, 0.8, 1.0)),
        "finite": critique(world, 4, (0.0, math.inf, 0.0)),
        "no ranges": critique(world, 4),
    }
    for message, response in refusals.items():
        assert not response.success and message in response.message, (message, response.message)

    # A learner that answers too late (after the critic's learner_timeout of 1 s), and then with
    # success: the critic has refused by then, and the late answer changes nothing either. The
    # real learner cannot be made slow, so a stand-in serves the service; it answers once the
    # critic has refused.
    refused = threading.Event()
    requests: list[ApplyCritique.Request] = []

    def slow(request: ApplyCritique.Request, response: ApplyCritique.Response) -> ApplyCritique.Response:
        requests.append(request)
        refused.wait(TIMEOUT)
        response.success, response.memory_revision, response.datapoint, response.group = True, 1, [3], [0]
        return response

    with spinning_node("slow_learner") as learner:
        learner.create_service(ApplyCritique, "/nobody/apply_critique", slow)
        def answered_late() -> Critique.Response | None:  # once the critic has discovered the service
            response = critique(world, 4, (0.2, 0.6, 0.0))
            return None if "no learner answers" in response.message else response

        late = wait_for(answered_late, TIMEOUT)
        refused.set()
        assert late is not None, "the critic never found the stand-in learner"
        assert not late.success and "did not answer /nobody/apply_critique within 1 s" in late.message
        # (The one request normally arrives; DDS may drop a request sent just as the service
        # appeared, which the critic takes as no answer all the same.)
        assert len(requests) <= 1
        assert all((r.episode_id, list(r.steps), list(r.g)) == (4, list(range(5, 15)), [0.0] * 10)
                   for r in requests)
        assert service(world, ListEpisodes, "list_episodes", ListEpisodes.Request()).episodes  # still serving
    assert not log_path.exists()
    # Published critiques are transient local: a subscriber that joins now gets every one. After
    # it matched, a wait (bounded; this can only miss a message, never invent one) finds none.
    received: list[CritiqueMsg] = []
    subscription = world.node.create_subscription(CritiqueMsg, "lfd/critique", received.append, EVENT_QOS)
    assert wait_for(lambda: subscription.get_publisher_count() > 0, TIMEOUT)
    wait_for(lambda: received, 2.0)
    assert received == []
    assert all(math.isnan(g) for g in get_episode(world, 4).g)


def test_a_restarted_critic_keeps_its_episodes_and_their_labels(
        world: World, node_processes: list, tmp_path: Path, log_path: Path) -> None:
    """Issue 13: a critique with a time of 1.8e299 s killed the critic (an OverflowError), which
    lost every episode it held; restarted, it refused them all ("0 of N states"). Now it refuses
    the critique and stays up, and a critic killed and restarted serves the episodes it had,
    with their labels, and takes their critique."""
    world.episode(6, steps=30)
    assert wait_for(lambda: complete(world, 6), TIMEOUT)

    def applied(request: ApplyCritique.Request, response: ApplyCritique.Response) -> ApplyCritique.Response:
        response.success, response.memory_revision = True, 3
        response.datapoint, response.group, response.m_before, response.m_after = [7], [0], [1.0], [1.5]
        return response

    with spinning_node("learner_stand_in") as learner:
        learner.create_service(ApplyCritique, "/nobody/apply_critique", applied)
        huge = critique(world, 6, (0.0, 1.8e299, 0.0))
        assert not huge.success and "outside the episode" in huge.message
        assert wait_for(lambda: critique(world, 6, (0.2, 0.6, 0.0)).success, TIMEOUT)
        before = get_episode(world, 6)
        assert [g for g in before.g if not math.isnan(g)] == [0.0] * 10
        first = node_processes[-1]
        os.killpg(first.pid, signal.SIGKILL)
        start_critic(node_processes, tmp_path, log_path, name="critic-again")
        # Clients made now, asked until they answer: a request can go to the dead critic, which
        # discovery lists for a while, or reach the new one before it matched the client.
        get_client = world.node.create_client(GetEpisode, "/critic/get_episode")
        critique_client = world.node.create_client(Critique, "/critic/critique")
        list_client = world.node.create_client(ListEpisodes, "/critic/list_episodes")

        def answer(client: object, request: object) -> object | None:
            try:
                return call_service(client, request, 3.0)
            except TimeoutError:
                return None

        after = wait_for(lambda: answer(get_client, GetEpisode.Request(episode_id=6)), 3 * TIMEOUT)
        assert after is not None and after.success, "the restarted critic does not serve episode 6"
        assert after.robot_path == before.robot_path and after.ball_path == before.ball_path
        assert after.decisions == before.decisions and after.episode == before.episode
        assert np.array_equal(after.g, before.g, equal_nan=True)
        good = Critique.Request(episode_id=6, source="test",
                                ranges=[CritiqueRange(start=0.6, end=0.8, g=1.0)])
        assert wait_for(lambda: answer(critique_client, good), TIMEOUT).success
    assert [e.episode_id for e in wait_for(lambda: answer(list_client, ListEpisodes.Request()),
                                           TIMEOUT).episodes] == [6]
    assert "restored 1 episodes" in (tmp_path / "critic-again.log").read_text()


def test_a_learner_that_has_not_taken_the_end_yet_is_asked_again(world: World) -> None:
    """The critic has an episode's END when it asks the learner, which may not have taken it yet
    on a busy machine (it comes on its own topic): "has not ended" is asked again, within the
    learner's timeout, and the critique goes through."""
    world.episode(7, steps=20)
    assert wait_for(lambda: complete(world, 7), TIMEOUT)
    answers: list[str] = []

    def behind(request: ApplyCritique.Request, response: ApplyCritique.Response) -> ApplyCritique.Response:
        if len(answers) < 2:
            response.success, response.message = False, f"episode {request.episode_id} has not ended"
        else:
            response.success, response.memory_revision = True, 1
        answers.append(response.message)
        return response

    with spinning_node("behind_learner") as learner:
        learner.create_service(ApplyCritique, "/nobody/apply_critique", behind)
        def answered() -> Critique.Response | None:  # once the critic has discovered the service
            response = critique(world, 7, (0.0, 0.4, 0.0))
            return None if "no learner answers" in response.message else response

        response = wait_for(answered, TIMEOUT)
    assert response is not None and response.success, response
    assert answers == ["episode 7 has not ended"] * 2 + [""]


def test_an_episode_with_missing_decisions_is_critiqued_on_the_steps_there_are(
        world: World, log_path: Path) -> None:
    """Three of 30 decisions never come (steps the learner did not take): after decision_wait
    the episode is served and critiqued, its steps with a decision labelled, the gaps named."""
    requests: list[ApplyCritique.Request] = []

    def learner(request: ApplyCritique.Request, response: ApplyCritique.Response) -> ApplyCritique.Response:
        requests.append(request)
        response.success, response.memory_revision, response.datapoint, response.group = True, 3, [1], [0]
        return response

    world.node.create_service(ApplyCritique, "/nobody/apply_critique", learner)
    world.decisions = Dropping(world.decisions, {10, 11, 12})
    world.episode(6, steps=30)
    served = wait_for(lambda: complete(world, 6), TIMEOUT)
    assert served is not None, get_episode(world, 6).message
    assert "3 of its 30 steps have no decision" in served.message
    assert [d.step for d in served.decisions] == [k for k in range(30) if k not in (10, 11, 12)]
    response = critique(world, 6, (0.0, 0.6, 0.0))
    assert response.success, response.message
    assert "3 steps in the ranges have no decision of the learner (at 0.4, 0.44, 0.48 s): not labelled" \
        in response.message
    assert list(requests[-1].steps) == [k for k in range(15) if k not in (10, 11, 12)]


class Dropping:
    """A publisher that loses the decisions of some steps."""

    def __init__(self, publisher: object, lost: set[int]) -> None:
        self.publisher, self.lost = publisher, lost

    def publish(self, msg: Decision) -> None:
        if msg.step not in self.lost:
            self.publisher.publish(msg)

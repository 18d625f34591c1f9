"""The critic in the whole graph over real DDS: simulator (lockstep, stamped commands), teacher,
learner and critic as processes, started as `ros2 run` would. The teacher demonstrates a few
episodes, the learner drives critique episodes, and they are critiqued through the critic's
service and with the `teach` tools; what changed is read from the learner's memory file.
"""

from __future__ import annotations

import math
import subprocess
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from lfd_critic.critique_log import read_log
from lfd_critic.plot import AXES_RECT, BAD, GOOD
from lfd_experiment.graph import (
    ENDPOINTS,
    NodeProcess,
    executable_path,
    node_process,
    ros_arguments,
    wait_for_endpoints,
)
from lfd_learner.memory_file import load_memory
from lfd_learner.messages import to_ns
from lfd_learner.nodes import EVENT_QOS, STATUS_QOS
from matplotlib.colors import to_rgb
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import call_service, spinning_node, wait_for

from lfd_msgs.msg import Critique as CritiqueMsg
from lfd_msgs.msg import CritiqueRange, Decision, EpisodeEvent, MemoryStatus
from lfd_msgs.srv import ApplyCritique, Critique, GetEpisode, Reset

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
TIMEOUT = 60.0  # s for anything over DDS: four nodes on two shared cores
TRAINING = 8  # demonstrations, I_train 0..7
MIN_STEPS = 20  # a critique episode long enough to flag a chunk of


@dataclass
class Graph:
    node: Node
    processes: list[NodeProcess]
    memory_file: Path
    log_file: Path
    directory: Path
    ends: dict[int, EpisodeEvent] = field(default_factory=dict)
    decisions: defaultdict[int, list[Decision]] = field(default_factory=lambda: defaultdict(list))
    critiques: list[CritiqueMsg] = field(default_factory=list)
    status: list[MemoryStatus] = field(default_factory=list)
    next_condition: int = 0

    def call(self, service_type: type, name: str, request: object) -> object:
        return call_service(self.node.create_client(service_type, name), request, TIMEOUT)

    def run(self, phase: str, set_name: str, index: int) -> EpisodeEvent:
        """One episode from a stored initial condition, to its END."""
        response = self.call(Reset, "/simulator/reset", Reset.Request(phase=phase, set=set_name, index=index))
        assert response.success, response.message
        end = wait_for(lambda: self.ends.get(response.episode_id), TIMEOUT)
        assert end is not None, f"episode {response.episode_id} did not end"
        return end

    def critique_episode(self) -> tuple[EpisodeEvent, list[Decision]]:
        """A critique-phase episode of at least MIN_STEPS steps, complete at the critic, and its
        decision trace as the learner published it."""
        for _ in range(20):
            end = self.run("critique", "critiq", self.next_condition)
            self.next_condition += 1
            if end.steps >= MIN_STEPS:
                break
        assert end.steps >= MIN_STEPS, f"no critique episode of {MIN_STEPS} steps in I_critiq 0-19"
        trace = wait_for(lambda: [d for d in self.decisions[end.episode_id] if d.step < end.steps]
                         if len(self.decisions[end.episode_id]) >= end.steps else None, TIMEOUT)
        assert trace is not None and [d.step for d in trace] == list(range(end.steps))
        assert wait_for(lambda: self.get_episode(end.episode_id).success, TIMEOUT), \
            self.get_episode(end.episode_id).message
        return end, trace

    def get_episode(self, episode_id: int) -> GetEpisode.Response:
        return self.call(GetEpisode, "/critic/get_episode", GetEpisode.Request(episode_id=episode_id))

    def critique(self, episode_id: int, *ranges: tuple[float, float, float]) -> Critique.Response:
        request = Critique.Request(episode_id=episode_id, source="human",
                                   ranges=[CritiqueRange(start=a, end=b, g=g) for a, b, g in ranges])
        return self.call(Critique, "/critic/critique", request)

    def teach(self, *args: str) -> subprocess.CompletedProcess[str]:
        """The `teach` executable, as `ros2 run lfd_critic teach` finds it."""
        return subprocess.run([str(executable_path("lfd_critic", "teach")), *args], capture_output=True,
                              text=True, timeout=120, cwd=REPO)


def start(processes: list[NodeProcess], package: str, executable: str, directory: Path,
          **parameters: object) -> None:
    arguments = ros_arguments([PARAMETERS], parameters, node_name=executable)
    processes.append(node_process(package, executable, arguments=arguments, log_dir=directory).start())


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Graph]:
    """The four nodes, a memory of TRAINING demonstrations; everything is stopped afterwards."""
    directory = tmp_path_factory.mktemp("critic_graph")
    memory_file, log_file = directory / "memory.npz", directory / "critiques.jsonl"
    processes: list[NodeProcess] = []
    lockstep = {"stamped_cmd": True, "use_sim_time": True}
    try:
        start(processes, "lfd_sim", "simulator", directory, clock_mode="lockstep", stamped_cmd=True,
              initial_conditions=str(REPO / "config" / "initial_conditions.csv"))
        start(processes, "lfd_sim", "teacher", directory, **lockstep)
        start(processes, "lfd_learner", "learner", directory, memory_file=str(memory_file), **lockstep)
        start(processes, "lfd_critic", "critic", directory, critique_log=str(log_file), use_sim_time=True,
              learner_timeout=TIMEOUT, episode_dir=str(directory / "episodes"))
        with spinning_node("critic_graph_test") as node:
            graph = Graph(node, processes, memory_file, log_file, directory)
            node.create_subscription(EpisodeEvent, "lfd/episode", lambda m: m.event == EpisodeEvent.END
                                     and graph.ends.setdefault(m.episode_id, m), EVENT_QOS)
            trace = graph.decisions
            node.create_subscription(Decision, "lfd/decision", lambda m: trace[m.episode_id].append(m),
                                     QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                                reliability=ReliabilityPolicy.RELIABLE))
            node.create_subscription(CritiqueMsg, "lfd/critique", graph.critiques.append, EVENT_QOS)
            node.create_subscription(MemoryStatus, "lfd/memory", graph.status.append, STATUS_QOS)
            for service_type, name in ((Reset, "/simulator/reset"), (Critique, "/critic/critique"),
                                       (ApplyCritique, "/learner/apply_critique")):
                assert node.create_client(service_type, name).wait_for_service(TIMEOUT), f"no {name}"
            assert wait_for(lambda: graph.status, TIMEOUT), "no learner"
            wait_for_endpoints(node, ENDPOINTS, TIMEOUT)
            for index in range(TRAINING):
                graph.run("train", "train", index)
                assert wait_for(lambda index=index: graph.status[-1].trajectories == index + 1, TIMEOUT)
            for process in processes:
                process.check_running()
            yield graph
    finally:
        for process in reversed(processes):
            process.stop()


def test_bad_critiques_change_nothing_and_a_good_one_changes_exactly_its_datapoints(graph: Graph) -> None:
    end, trace = graph.critique_episode()
    episode_id, steps = end.episode_id, end.steps
    duration = (to_ns(end.end_stamp) - to_ns(end.start_stamp)) / 1e9
    step_time = [(to_ns(d.header.stamp) - to_ns(end.start_stamp)) / 1e9 for d in trace]
    before_bytes = graph.memory_file.read_bytes()
    before = load_memory(graph.memory_file)
    published_before, logged_before = len(graph.critiques), read_log(graph.log_file)
    train_episode = min(graph.ends)  # the first demonstration: the learner did not drive it

    refusals = {
        "episode 999 is not known": graph.critique(999, (0.0, 0.4, 0.0)),
        "start must be before end": graph.critique(episode_id, (0.6, 0.2, 0.0)),
        "outside the episode": graph.critique(episode_id, (0.2, duration + 0.04, 0.0)),
        "overlap with different labels": graph.critique(episode_id, (0.0, 0.4, 0.0), (0.36, 0.6, 1.0)),
        "finite": graph.critique(episode_id, (math.nan, 0.4, 0.0)),
        "no ranges": graph.critique(episode_id),
        "label g must be in [0, 1]": graph.critique(episode_id, (0.0, 0.4, 2.0)),
        "covers no step": graph.critique(episode_id, (0.01, 0.03, 0.0)),
        "nothing to critique": graph.critique(train_episode, (0.0, 0.1, 0.0)),
    }
    for message, response in refusals.items():
        assert not response.success and message in response.message, (message, response.message)
        assert graph.memory_file.read_bytes() == before_bytes
    assert read_log(graph.log_file) == logged_before

    # Bad: steps 5-14, good: steps 15-19, by their stamps in the trace.
    response = graph.critique(episode_id, (step_time[5], step_time[15], 0.0),
                              (step_time[15], step_time[20], 1.0))
    assert response.success, response.message
    flagged = {(d.datapoint[group], group) for d in trace[5:15] for group in range(len(d.datapoint))}
    assert (response.steps_bad, response.steps_good) == (10, 5)
    assert response.datapoints_updated == len(flagged)
    assert response.memory_revision == before.revision + 1

    after = load_memory(graph.memory_file)
    changed = {(int(j), int(g)) for j, g in np.argwhere(after.m != before.m)}
    assert changed == flagged  # exactly the datapoints used in the flagged steps
    assert all(after.m[j, g] > before.m[j, g] for j, g in flagged)
    for name in ("observations", "actions", "trajectory", "step"):
        assert np.array_equal(getattr(after, name), getattr(before, name))
    assert after.revision == before.revision + 1

    # The refused critiques were not published: the next one on the topic is the accepted one.
    published = wait_for(lambda: graph.critiques[published_before:], TIMEOUT)
    assert published is not None and len(published) == 1
    (published,) = published
    assert (published.episode_id, published.source) == (episode_id, "human")
    assert list(published.steps) == list(range(5, 20)) and list(published.g) == [0.0] * 10 + [1.0] * 5
    assert (published.memory_revision, published.datapoints_updated) == (after.revision, len(flagged))
    (logged,) = read_log(graph.log_file)[len(logged_before):]
    assert (logged.episode_id, logged.source, logged.steps, logged.labels) == (
        episode_id, "human", tuple(range(5, 20)), (0.0,) * 10 + (1.0,) * 5)
    assert (logged.memory_revision, logged.datapoints_updated) == (after.revision, len(flagged))
    labels = list(graph.get_episode(episode_id).g)
    assert labels[5:20] == [0.0] * 10 + [1.0] * 5
    assert all(math.isnan(g) for g in labels[:5] + labels[20:])
    assert len(labels) == steps


def test_the_teach_tools(graph: Graph) -> None:
    end, trace = graph.critique_episode()
    episode_id = end.episode_id
    logged = len(read_log(graph.log_file))

    listing = graph.teach("episodes", "-n", "100")
    assert listing.returncode == 0, listing.stderr
    line = next(line for line in listing.stdout.splitlines() if line.split()[:1] == [str(episode_id)])
    assert line.split()[1:3] == ["critique", f"critiq/{end.initial_condition.index}"]

    def at(k: int) -> str:
        return f"{(to_ns(trace[k].header.stamp) - to_ns(end.start_stamp)) / 1e9:g}"

    first = end.steps // 2 - 8  # mid-episode, where the robot has got going: the colours show
    applied = graph.teach("critique", str(episode_id), "--bad", f"{at(first)}:{at(first + 10)}",
                          "--good", f"{at(first + 10)}:{at(first + 16)}")
    assert applied.returncode == 0, applied.stderr
    assert applied.stdout.startswith(f"applied to episode {episode_id}: 10 steps bad, 6 good")
    assert len(read_log(graph.log_file)) == logged + 1

    png = graph.directory / "drawn.png"
    drawn = graph.teach("draw", str(episode_id), "-o", str(png), "--parameters", str(PARAMETERS))
    assert drawn.returncode == 0, drawn.stderr
    image = matplotlib.image.imread(png)[:, :, :3]
    plot_area = image[:, : int((AXES_RECT[0] + AXES_RECT[2]) * image.shape[1])]  # not the legend
    for colour in (BAD, GOOD):  # the critique just given shows
        assert (np.linalg.norm(plot_area - np.array(to_rgb(colour)), axis=2) < 0.12).sum() > 50, colour

    refused = graph.teach("critique", str(episode_id), "--bad", "1:0.5")
    assert refused.returncode == 1 and "critique refused" in refused.stderr and "before end" in refused.stderr
    unknown = graph.teach("critique", "999", "--label", "0:1:0.5")
    assert unknown.returncode == 1 and "episode 999 is not known" in unknown.stderr
    assert len(read_log(graph.log_file)) == logged + 1

    nobody = graph.teach("--critic", "/nobody", "--timeout", "1", "episodes")
    assert nobody.returncode == 1 and "no critic node answers /nobody/list_episodes" in nobody.stderr

    automatic = graph.teach("auto", str(episode_id), "--parameters", str(PARAMETERS))
    assert automatic.returncode == 0, automatic.stderr
    verdict = automatic.stdout.splitlines()[0]
    assert verdict.startswith(("satisfied:", "gives up:", "flags ")), automatic.stdout
    if verdict.startswith("flags "):
        assert "applied to episode" in automatic.stdout
        assert read_log(graph.log_file)[-1].source == "auto"

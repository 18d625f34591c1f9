"""Demonstrating with a teleop, as a person does: the simulator in real time, the learner, the
recorder (given relative topic names, as the README's recipe gives them), and a separate
process publishing Twist like teleop_twist_keyboard (teleop_person.py: key-press steps at its
own rate, a reaction delay, pauses). Each demonstration is marked with the learner's
~/demonstrate (`teach demo start|stop`); the memory is built from the bag with `offline memory`,
and a fresh learner with it then drives and intercepts the ball at least once.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from lfd_bag.bag_contents import RecordedDemonstration, read_recording
from lfd_bag.offline_cli import main as offline
from lfd_experiment.graph import NodeProcess, executable_path, node_process, ros_arguments
from lfd_learner.memory_file import load_memory
from lfd_learner.nodes import EVENT_QOS
from ros_helpers import call_service, spinning_node, wait_for
from std_srvs.srv import SetBool

from lfd_msgs.msg import DemonstrationEvent, EpisodeEvent, InitialCondition
from lfd_msgs.srv import Reset

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
TIMEOUT = 60.0
# Slow balls within reach, the robot at the origin facing +x: (ball x, y, vx, vy).
CONDITIONS = [(2.5, 0.8, -0.4, 0.0), (2.5, -0.8, -0.4, 0.0), (2.0, 1.4, -0.2, -0.2),
              (2.0, -1.4, -0.2, 0.2), (3.0, 0.3, -0.5, 0.1), (1.8, 1.0, 0.0, -0.3)]
STOPPED_BY_HAND = 5  # the last demonstration the person ends with `teach demo stop`


def teach(*args: str) -> subprocess.CompletedProcess[str]:
    """The `teach` executable, as `ros2 run lfd_critic teach` finds it."""
    return subprocess.run([str(executable_path("lfd_critic", "teach")), *args], capture_output=True,
                          text=True, timeout=120)


def condition(ball: tuple[float, float, float, float]) -> InitialCondition:
    return InitialCondition(ball_x=ball[0], ball_y=ball[1], ball_vx=ball[2], ball_vy=ball[3])


def start(node_processes: list, package: str, executable: str, log_dir: Path,
          **parameters: object) -> NodeProcess:
    process = node_process(package, executable, log_dir=log_dir, arguments=ros_arguments(
        [PARAMETERS], parameters, node_name=executable))
    node_processes.append(process.start())
    return process


def test_a_teleop_demonstrates_marked_runs_and_the_learner_intercepts(
        node_processes: list, tmp_path: Path) -> None:
    start(node_processes, "lfd_sim", "simulator", tmp_path,
          initial_conditions=str(REPO / "config" / "initial_conditions.csv"))
    learner = start(node_processes, "lfd_learner", "learner", tmp_path,
                    memory_file=str(tmp_path / "live.npz"))
    bag = tmp_path / "session"
    recorder = start(node_processes, "lfd_bag", "recorder", tmp_path, output=str(bag),
                     topics=["odom", "ball", "cmd_vel", "lfd/episode", "lfd/demonstration"])
    person = NodeProcess("teleop", [sys.executable, str(Path(__file__).with_name("teleop_person.py"))],
                         log_path=tmp_path / "teleop.log")
    node_processes.append(person.start())

    with spinning_node("teleop_test") as node:
        ends: dict[int, EpisodeEvent] = {}
        marks: list[DemonstrationEvent] = []

        def on_episode(msg: EpisodeEvent) -> None:
            if msg.event == EpisodeEvent.END:
                ends[msg.episode_id] = msg

        node.create_subscription(EpisodeEvent, "lfd/episode", on_episode, EVENT_QOS)
        node.create_subscription(DemonstrationEvent, "lfd/demonstration", marks.append, EVENT_QOS)
        reset = node.create_client(Reset, "/simulator/reset")
        demonstrate = node.create_client(SetBool, "/learner/demonstrate")

        def run(phase: str, ball: tuple[float, float, float, float], stop_after: float = 0.0) -> EpisodeEvent:
            """An episode from the condition, to its END; the demonstration stopped by hand
            stop_after s into it, if given."""
            response = call_service(reset, Reset.Request(phase=phase, initial_condition=condition(ball)),
                                    TIMEOUT)
            assert response.success, response.message
            if stop_after:
                time.sleep(stop_after)
                assert call_service(demonstrate, SetBool.Request(data=False), TIMEOUT).success
            end = wait_for(lambda: ends.get(response.episode_id), TIMEOUT)
            assert end, f"episode {response.episode_id} did not end"
            return end

        def stops() -> list[DemonstrationEvent]:
            return [m for m in marks if m.event == DemonstrationEvent.STOP]

        # Until every node is up and matched: the recorder and the person see the episodes.
        assert wait_for(lambda: node.count_subscribers("/lfd/episode") >= 3
                        and node.count_subscribers("/cmd_vel") >= 3
                        and node.count_publishers("/cmd_vel") >= 2, TIMEOUT), "graph incomplete"
        time.sleep(3.5)  # one discovery announcement period: every reader matched (graph.py)

        for k, ball in enumerate(CONDITIONS):
            if k == 0:
                assert teach("demo", "start").stdout.endswith("starts with the next episode\n")
            else:
                answer = call_service(demonstrate, SetBool.Request(data=True), TIMEOUT)
                assert answer.success and answer.message.endswith("starts with the next episode"), \
                    answer.message
            # "teacher": a phase the learner neither records nor drives; the mark makes it a demonstration.
            run("teacher", ball, stop_after=1.5 if k == STOPPED_BY_HAND else 0.0)
            assert wait_for(lambda k=k: len(stops()) > k, TIMEOUT), "the demonstration was not added"
        person.stop()
        assert recorder.stop() == 0
        refused = teach("demo", "stop")  # none runs: the person is told so
        assert (refused.returncode, refused.stderr) == (1, "teach: no demonstration is running\n")
        stopped = stops()
        assert len(stopped) == len(CONDITIONS)
        reasons = [m.reason for m in stopped]
        assert reasons[STOPPED_BY_HAND] == "stopped"
        assert all(r.startswith("episode") and r.endswith("ended") for i, r in enumerate(reasons)
                   if i != STOPPED_BY_HAND), reasons
        # The reaction delay is no datapoint: fewer datapoints than steps recorded.
        recording = read_recording(bag)
        demonstrations = [e for e in recording.events if isinstance(e, RecordedDemonstration)]
        assert [d.demonstration_id for d in demonstrations] == [m.demonstration_id for m in stopped]

        memory_file = tmp_path / "memory.npz"
        assert offline(["memory", str(bag), "-o", str(memory_file), "--params", str(PARAMETERS)]) == 0
        memory = load_memory(memory_file)
        assert sorted(set(memory.trajectory.tolist())) == sorted(m.demonstration_id for m in stopped)
        for d in demonstrations:  # each starts at the person's first key, not at the episode's start
            steps = int((memory.trajectory == d.demonstration_id).sum())
            assert 10 <= steps < (d.end_ns - d.start_ns) / 40e6, (d, steps)

        # A fresh learner with the memory from the bag drives the demonstrated conditions.
        learner.stop()
        start(node_processes, "lfd_learner", "learner", tmp_path, memory_file=str(memory_file))
        assert wait_for(lambda: node.count_publishers("/cmd_vel") >= 1
                        and node.count_subscribers("/lfd/episode") >= 1, TIMEOUT)
        time.sleep(3.5)
        outcomes = [run("test", ball).outcome for ball in CONDITIONS[:4]]
        print(f"outcomes of the learner: {outcomes}; datapoints per demonstration: "
              f"{[m.datapoints for m in stopped]}")
        assert EpisodeEvent.OUTCOME_SUCCESS in outcomes, outcomes

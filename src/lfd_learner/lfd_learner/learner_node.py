"""The learner node: records demonstrations into its memory M, drives with pi = NN(o, M), and
applies the teacher's critique to M (paper sections 4.2 and 5.1, Eq. 2, 3 and 9).

Besides what every ControllerNode does (controller_node.py):
    records    in record_phases (train), the commands on cmd_vel, whoever sends them, paired
               with its own observations (demonstration.py); at the episode's end the
               demonstration is added to M and M is saved
    publishes  lfd/decision (lfd_msgs/Decision) at every step it drives: the trace credit
               assignment needs; lfd/memory (lfd_msgs/MemoryStatus) whenever M changes
    serves     ~/apply_critique (lfd_msgs/srv/ApplyCritique): Eq. 3 over per-step labels of an
               episode it drove; M is saved before the answer, and a refused request (or a
               failed save) leaves M and its file exactly as they were
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.controller_node import INPUT_QOS, ControllerNode, Episode, Role, spin
from lfd_learner.critique_update import CritiqueError
from lfd_learner.demonstration import DemonstrationRecorder
from lfd_learner.learner import Learner
from lfd_learner.memory import Memory
from lfd_learner.memory_file import MemoryFileError, load_memory, save_memory
from lfd_learner.messages import decision_msg, to_time
from lfd_learner.serialized import command_from_data
from lfd_msgs.msg import Decision, EpisodeEvent, MemoryStatus
from lfd_msgs.srv import ApplyCritique

STATUS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
TRACE_QOS = INPUT_QOS  # the critic and the recorder need every decision


class LearnerNode(ControllerNode):
    """The ROS side of a Learner (learner.py): topics and services around it."""

    def __init__(self) -> None:
        super().__init__("learner", drive_phases=["critique", "test"], record_phases=["train"])
        memory_file = self.declare_parameter("memory_file", "~/.ros/lfd/memory.npz").value
        self.memory_file = Path(memory_file).expanduser()
        lookup = self.declare_parameter("lookup", "grouped").value
        kappa = self.declare_parameter("kappa", 0.1).value
        cap = self.declare_parameter("cap", 1.0).value
        traces_kept = self.declare_parameter("traces_kept", 500).value
        self.demonstration_grace = self.declare_parameter("demonstration_grace", 1.0).value

        if self.memory_file.exists():
            memory = load_memory(self.memory_file)  # a bad file stops the node with its reason
            if memory.lookup != lookup:
                raise MemoryFileError(f"{self.memory_file}: memory uses the {memory.lookup!r} "
                                      f"lookup, the learner is configured for {lookup!r}")
            self.get_logger().info(f"loaded {len(memory)} datapoints (revision {memory.revision}) "
                                   f"from {self.memory_file}")
        else:
            memory = Memory.empty(lookup)
            self.get_logger().info(f"no memory at {self.memory_file} yet: demonstrate the task")
        self.learner = Learner(memory, self.limits, self.dt, kappa=kappa, cap=cap,
                               traces_kept=traces_kept)
        self.controller = self.learner.controller

        self._recording: tuple[Episode, DemonstrationRecorder] | None = None
        # Commands that arrive before the START event of their demonstration.
        self._early_commands: deque[tuple[int, Command]] = deque(maxlen=64)
        self._grace_timer = None

        self.decision_publisher = self.create_publisher(Decision, "lfd/decision", TRACE_QOS)
        self._decision = Decision()  # refilled at every step (messages.decision_msg)
        self.status_publisher = self.create_publisher(MemoryStatus, "lfd/memory", STATUS_QOS)
        # Raw: the commands on cmd_vel are decoded only when they can be a demonstration's, not
        # the learner's own at every step it drives (decoding one costs as much as sending it).
        self.create_subscription(self._cmd_type, "cmd_vel", self._on_teacher_command, INPUT_QOS,
                                 raw=True)
        self.create_service(ApplyCritique, "~/apply_critique", self._on_apply_critique)
        self._publish_status()

    @property
    def memory(self) -> Memory:
        return self.learner.memory

    # Driving ------------------------------------------------------------------------------

    def on_step(self, step: Step, episode: Episode | None) -> None:
        episode_id = episode.episode_id if episode else 0
        self.decision_publisher.publish(decision_msg(step, episode_id, self.memory.revision,
                                                     self._decision))
        self.learner.record(episode_id, step)

    def on_episode_start(self, episode: Episode) -> None:
        if self._recording is not None:
            self._finish_demonstration()
        if episode.role is Role.DRIVE:
            self.learner.begin_episode(episode.episode_id)
        elif episode.role is Role.RECORD:
            recorder = self.learner.recorder()
            for stamp, command in self._early_commands:
                if stamp >= episode.start_ns:
                    recorder.add_command(stamp, command)
            self._early_commands.clear()
            self._recording = (episode, recorder)

    def on_episode_end(self, episode: Episode) -> None:
        if episode.role is Role.DRIVE:
            self.learner.end_episode(episode.episode_id, episode.end_ns)
        if self._recording is not None and self._recording[0] is episode:
            if self._demonstration_complete():
                self._finish_demonstration()
            elif self._grace_timer is None:
                # On the steady clock: sim time stands still after a lockstep run's last step.
                self._grace_timer = self.create_timer(self.demonstration_grace, self._finish_demonstration,
                                                      clock=Clock(clock_type=ClockType.STEADY_TIME))

    # Recording ----------------------------------------------------------------------------

    def on_observation(self, stamp_ns: int, observation: np.ndarray, episode: Episode) -> None:
        if self._recording is not None and self._recording[0] is episode:
            self._recording[1].add_observation(stamp_ns, observation)
            if episode.end_ns is not None and self._demonstration_complete():
                self._finish_demonstration()

    def _on_teacher_command(self, data: bytes) -> None:
        if self._driving():
            return  # the learner's own command
        stamp, command = command_from_data(data, self.stamped_cmd)
        if stamp is None:
            stamp = self.get_clock().now().nanoseconds
        if self._recording is None:
            self._early_commands.append((stamp, command))
            return
        episode, recorder = self._recording
        if not recorder.add_command(stamp, command):
            self.get_logger().error("ignoring a demonstrated command that is not finite",
                                    throttle_duration_sec=1.0)
        elif episode.end_ns is not None and self._demonstration_complete():
            self._finish_demonstration()

    def _recorded(self, episode: Episode, recorder: DemonstrationRecorder) -> tuple[int, int]:
        """Steps of the episode observed, and how many of them lack the teacher's command
        (counted only with stamped commands, which tell their step)."""
        missing = recorder.missing_commands(episode.end_ns) if self.stamped_cmd else 0
        return recorder.steps_before(episode.end_ns), missing

    def _demonstration_complete(self) -> bool:
        """Every step the episode took has its observation and command: it can be added."""
        episode, recorder = self._recording
        return self._recorded(episode, recorder) == (episode.steps, 0)

    def _finish_demonstration(self) -> None:
        if self._grace_timer is not None:
            self._grace_timer.cancel()
            self.destroy_timer(self._grace_timer)
            self._grace_timer = None
        if self._recording is None:
            return
        episode, recorder = self._recording
        self._recording = None
        end_ns = episode.end_ns
        if end_ns is None or episode.outcome == EpisodeEvent.OUTCOME_ABORTED:
            self.get_logger().warning(f"episode {episode.episode_id} did not end: not recorded")
            return
        recorded, missing = self._recorded(episode, recorder)
        if recorded < episode.steps or missing:
            # Stamped commands tell their step: one missing was lost, and a demonstration with
            # a hole would teach the robot to hold its speed there. Better none.
            self.get_logger().error(f"episode {episode.episode_id}: {recorded} of {episode.steps} "
                                    f"steps observed, {missing} without the teacher's command: "
                                    "not recorded")
            return
        if self._commit(self.learner.with_demonstration(episode.episode_id, recorder, end_ns)):
            self._publish_status()

    # Critique -----------------------------------------------------------------------------

    def _on_apply_critique(self, request: ApplyCritique.Request,
                           response: ApplyCritique.Response) -> ApplyCritique.Response:
        response.memory_revision = self.memory.revision
        try:
            memory, changes = self.learner.critique(request.episode_id, list(request.steps),
                                                    list(request.g))
        except CritiqueError as error:
            response.success, response.message = False, str(error)
            return response
        if not self._commit(memory):
            response.success, response.message = False, f"could not save {self.memory_file}"
            return response
        self._publish_status()
        response.success = True
        bad = sum(g < 1.0 for g in request.g)
        response.message = f"{bad} bad steps, {len(changes)} scaling factors raised"
        response.memory_revision = memory.revision
        response.datapoint = [change.datapoint for change in changes]
        response.group = [change.group for change in changes]
        response.m_before = [change.m_before for change in changes]
        response.m_after = [change.m_after for change in changes]
        return response

    # Memory -------------------------------------------------------------------------------

    def _commit(self, memory: Memory) -> bool:
        """Save, then use, the new memory; on a failed save keep the old one."""
        try:
            save_memory(memory, self.memory_file)
        except OSError as error:
            self.get_logger().error(f"could not save the memory to {self.memory_file}: {error}")
            return False
        self.learner.use(memory)
        return True

    def _publish_status(self) -> None:
        msg = MemoryStatus()
        msg.header.stamp = to_time(self.get_clock().now().nanoseconds)
        msg.lookup = self.memory.lookup
        msg.datapoints = len(self.memory)
        msg.trajectories = len(np.unique(self.memory.trajectory))
        msg.last_trajectory = int(self.memory.trajectory[-1]) if len(self.memory) else 0
        msg.revision = self.memory.revision
        msg.file = str(self.memory_file)
        self.status_publisher.publish(msg)


def main(args: list[str] | None = None) -> None:
    spin(LearnerNode, args)


if __name__ == "__main__":
    main()

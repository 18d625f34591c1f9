"""The learner node: records demonstrations into its memory M, drives with pi = NN(o, M), and
applies the teacher's critique to M (paper sections 4.2 and 5.1, Eq. 2, 3 and 9).

Besides what every ControllerNode does (controller_node.py):
    records    in record_phases (train), the commands on cmd_vel, whoever sends them, paired
               with its own observations (demonstration.py); at the episode's end the
               demonstration is added to M and M is saved
    publishes  lfd/decision (lfd_msgs/Decision) at every step it drives: the trace credit
               assignment needs; lfd/memory (lfd_msgs/MemoryStatus) whenever M changes
    serves     ~/apply_critique (lfd_msgs/srv/ApplyCritique): Eq. 3 over per-step labels of an
               episode it drove, with the advice operators some steps carry (learner.py); M is
               saved before the answer, and a refused request (or a failed save) leaves M and
               its file exactly as they were. Like every request to the node, one that arrives
               more than request_lifespan s after it was sent is dropped unseen
               (controller_node.py): one sent during a network partition would otherwise be
               applied when the link returns, long after the critic gave up on it and told the
               teacher it failed (not logged, not published, and sent again if the teacher
               retries); so request_lifespan must be at most the critic's learner_timeout.
               ~/approve (lfd_msgs/srv/Approve): an execution it drove enters M as a trajectory
               of its own; each approval goes out on lfd/approval (lfd_msgs/Approval)
               ~/demonstrate (std_srvs/srv/SetBool): true starts, false stops, a demonstration
               a person marks (with any teleop on cmd_vel); see below

Marked demonstrations, for a person with a teleop, next to a real base or in the simulated
graph. From a start the learner stops driving and records, from the first step it takes, every
step and the commands on cmd_vel; at the stop (or, following episodes, at the END of the episode
it lies in) the steps stamped before that moment make one demonstration, added to M as those of
a train episode are, with trajectory id one above the largest in M. Following episodes, a start
between episodes takes effect at the next episode's first step, and an episode recorded as a
demonstration this way is not recorded a second time for its phase. Both marks go out on
lfd/demonstration (lfd_msgs/DemonstrationEvent, the STOP once the demonstration is in M), so
that a bag holds where each demonstration starts and ends (`offline memory` segments by them).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.timer import Timer
from std_srvs.srv import SetBool

from lfd_learner.atomic_file import remove_orphans
from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.controller_node import ControllerNode
from lfd_learner.critique_update import CritiqueError
from lfd_learner.demonstration import DemonstrationRecorder
from lfd_learner.episode_gate import Episode, Role
from lfd_learner.learner import Learner
from lfd_learner.learner_settings import OPERATOR_UPDATES, LearnerSettings
from lfd_learner.memory import LOOKUPS, Memory
from lfd_learner.memory_file import MemoryFileError, load_memory, save_memory
from lfd_learner.messages import decision_cdr, set_time, to_time
from lfd_learner.nodes import COMMAND_QOS, DECISION_QOS, EVENT_QOS, STATUS_QOS, spin
from lfd_learner.operators import OperatorError, advice_of
from lfd_learner.parameters import Applier, declare, path_parameter
from lfd_learner.policy import ACTIONS, MODELS
from lfd_learner.publishing import HeldPublisher
from lfd_learner.serialized import command_from_data
from lfd_msgs.msg import Approval, Decision, DemonstrationEvent, EpisodeEvent, MemoryStatus
from lfd_msgs.srv import ApplyCritique, Approve


@dataclass
class MarkedDemonstration:
    """A demonstration a person started (and may have stopped) with ~/demonstrate."""

    demonstration_id: int
    recorder: DemonstrationRecorder
    start_ns: int | None = None  # the stamp of its first step, once taken
    end_ns: int | None = None  # steps stamped before this are in it, once stopped
    reason: str = ""


class LearnerNode(ControllerNode):
    """The ROS side of a Learner (learner.py): topics and services around it."""

    def __init__(self) -> None:
        super().__init__("learner", drive_phases=["critique", "test"], record_phases=["train"])
        declare(self, "memory_file", "~/.ros/lfd/memory.npz",
                "where M is loaded from at start and saved after every change")
        self.memory_file = path_parameter(self, "memory_file")
        declare(self, "lookup", "grouped", "the paper's two lookups (grouped) or one over all six "
                "observations (joint)", choices=tuple(LOOKUPS))
        declare(self, "kappa", 0.1, "Eq. 3: m += min(cap, kappa / D), from the next critique on",
                above=0.0, apply=self._setting("kappa"))
        declare(self, "cap", 1.0, "Eq. 3: the largest raise of m at one bad step, from the next "
                "critique on", above=0.0, apply=self._setting("cap"))
        declare(self, "traces_kept", 500, "executions whose decision traces are kept for critique",
                at_least=1)
        self.demonstration_grace = declare(self, "demonstration_grace", 1.0, "s of wall time to "
                                           "wait for a demonstration's last commands", above=0.0)
        declare(self, "demonstration_from_first_command", True,
                "a demonstration starts at the teacher's first non-zero command")
        declare(self, "actions", "delta", "what the learner learns: delta, section 5.1's 1-step "
                "differences of the commands; command, the commands the demonstrator sent",
                choices=ACTIONS)
        paper = LearnerSettings(self.limits, self.dt)
        for group in ("omega", "v"):
            declare(self, f"{group}_inputs", list(getattr(paper, f"{group}_inputs")),
                    f"the observations the {group} group's lookup sees (grouped lookup)")
            declare(self, f"{group}_model", "nearest", f"how the {group} group chooses: nearest (1-NN) "
                    "or local_linear (a weighted linear fit over its neighbours)", choices=MODELS)
            declare(self, f"{group}_neighbours", 1, f"datapoints the {group} group's model uses",
                    at_least=1)
        declare(self, "operator_update", "credit", "how an advice operator is taken: credit, on the "
                "datapoints used; execute, on the repeat, its steps added as datapoints",
                choices=OPERATOR_UPDATES)
        settings = LearnerSettings.from_parameters(
            {name: self.get_parameter(name).value
             for name in (*LearnerSettings.parameter_names(), "position_limit")})
        lookup = settings.lookup

        for orphan in remove_orphans(self.memory_file):
            self.get_logger().info(f"removed {orphan}, left by a save that was interrupted")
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
        self.learner = Learner(memory, settings)
        self.controller = self.learner.controller

        self._recording: tuple[Episode, DemonstrationRecorder] | None = None
        # Commands that arrive before the START event of their demonstration.
        self._early_commands: deque[tuple[int, Command]] = deque(maxlen=64)
        self._grace_timer: Timer | None = None
        self._marked: MarkedDemonstration | None = None
        self._marked_timer: Timer | None = None

        self.decision_publisher = HeldPublisher(self, Decision, "lfd/decision", DECISION_QOS)
        self.status_publisher = self.create_publisher(MemoryStatus, "lfd/memory", STATUS_QOS)
        # Raw: the commands on cmd_vel are decoded only when they can be a demonstration's, not
        # the learner's own at every step it drives (decoding one costs as much as sending it).
        self.create_subscription(self._cmd_type, "cmd_vel", self._on_teacher_command, COMMAND_QOS,
                                 raw=True)
        self.demonstration_publisher = self.create_publisher(DemonstrationEvent, "lfd/demonstration",
                                                             EVENT_QOS)
        self.approval_publisher = self.create_publisher(Approval, "lfd/approval", EVENT_QOS)
        self.create_service(ApplyCritique, "~/apply_critique", self._on_apply_critique,
                            qos_profile=self.request_qos)
        self.create_service(Approve, "~/approve", self._on_approve, qos_profile=self.request_qos)
        self.create_service(SetBool, "~/demonstrate", self._on_demonstrate, qos_profile=self.request_qos)
        self._publish_status()

    def _setting(self, name: str) -> Applier:
        """Applies a parameter of the learner's settings (checked as declared)."""
        def apply(value: Any) -> None:
            self.learner.settings = replace(self.learner.settings, **{name: value})
        return apply

    @property
    def memory(self) -> Memory:
        return self.learner.memory

    # Driving ------------------------------------------------------------------------------

    def on_step(self, step: Step, episode: Episode | None) -> None:
        episode_id = episode.episode_id if episode else 0
        self.decision_publisher.publish(decision_cdr(step, episode_id, self.memory.revision))
        self.learner.record(episode_id, step)

    def on_episode_start(self, episode: Episode) -> None:
        if self._recording is not None:
            self._finish_demonstration()
        marked = self._marked
        if marked is not None and (marked.end_ns is not None or marked.start_ns is not None):
            # Stopped and waiting for late steps, or a START without the END before it.
            self._stop_marked(episode.start_ns, f"episode {episode.episode_id} started")
            self._finish_marked()
        if self.demonstrating:
            return  # the person's demonstration takes this episode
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
        assert episode.end_ns is not None  # at its END
        marked = self._marked
        if marked is not None and marked.start_ns is not None and marked.end_ns is None:
            self._stop_marked(episode.end_ns, f"episode {episode.episode_id} ended")
        if episode.role is Role.DRIVE:
            synthesised = self.learner.end_episode(episode.episode_id, episode.end_ns)
            if synthesised is not None and self._commit(synthesised):
                self._publish_status()
        if self._recording is not None and self._recording[0] is episode:
            if not episode.begun:
                self._recording = None  # one it did not see run (ControllerNode logs it)
            elif self._demonstration_complete():
                self._finish_demonstration()
            elif self._grace_timer is None:
                # On the steady clock: sim time stands still after a lockstep run's last step.
                self._grace_timer = self.create_timer(self.demonstration_grace, self._finish_demonstration,
                                                      clock=Clock(clock_type=ClockType.STEADY_TIME))

    # Recording ----------------------------------------------------------------------------

    def records(self, stamp_ns: int) -> bool:
        marked = self._marked
        if not self.demonstrating or marked is None:
            return True
        if marked.start_ns is None:  # its first step: the observations start afresh here
            marked.start_ns = stamp_ns
            self.controller.reset()
            self._publish_mark(DemonstrationEvent.START, marked)
            self.get_logger().info(f"demonstration {marked.demonstration_id} started")
        return marked.start_ns <= stamp_ns and (marked.end_ns is None or stamp_ns < marked.end_ns)

    def on_observation(self, stamp_ns: int, observation: np.ndarray, episode: Episode | None) -> None:
        if self.demonstrating:
            assert self._marked is not None  # a demonstration marked with ~/demonstrate
            self._marked.recorder.add_observation(stamp_ns, observation)
            return
        recording = self._recording
        if recording is not None and recording[0] is episode:
            recording[1].add_observation(stamp_ns, observation)
            if recording[0].end_ns is not None and self._demonstration_complete():
                self._finish_demonstration()

    def _on_teacher_command(self, data: bytes) -> None:
        if self._driving():
            return  # the learner's own command
        stamp, command = command_from_data(data, self.stamped_cmd)
        if stamp is None:
            stamp = self.get_clock().now().nanoseconds
        if self._marked is not None:  # pairing drops those before its first step or at its end
            self._marked.recorder.add_command(stamp, command)
            return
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
        assert episode.end_ns is not None  # it ended
        missing = recorder.missing_commands(episode.end_ns) if self.stamped_cmd else 0
        return recorder.steps_before(episode.end_ns), missing

    def _demonstration_complete(self) -> bool:
        """Every step the episode took has its observation and command: it can be added."""
        assert self._recording is not None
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

    # Marked demonstrations ----------------------------------------------------------------

    def _on_demonstrate(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        marked = self._marked
        if request.data:
            if marked is not None and marked.end_ns is None:
                response.success = False
                response.message = f"demonstration {marked.demonstration_id} is already running"
                return response
            if marked is not None:  # stopped, waiting for its last steps: add it now
                self._finish_marked()
            ids = self.memory.trajectory
            demonstration_id = int(ids.max()) + 1 if len(ids) else 1
            self._marked = MarkedDemonstration(demonstration_id, self.learner.recorder())
            self.demonstrating = True
            self.controller.interrupt()
            if self._moving:  # now, not at the next tick, which may come after its first step
                self._withdraw(self.get_clock().now().nanoseconds)
            if self._recording is not None:
                self.get_logger().warning(f"episode {self._recording[0].episode_id} is not recorded: "
                                          f"demonstration {demonstration_id} takes it")
                self._recording = None
            waits = self.follow_episodes and (self.episode is None or self.episode.end_ns is not None)
            response.success = True
            response.message = (f"demonstration {demonstration_id} "
                                + ("starts with the next episode" if waits else "started"))
            return response
        if marked is None or marked.end_ns is not None:
            response.success, response.message = False, "no demonstration is running"
            return response
        self._stop_marked(self.get_clock().now().nanoseconds, "stopped")
        response.success = True
        response.message = f"demonstration {marked.demonstration_id} stopped"
        return response

    def _stop_marked(self, end_ns: int, reason: str) -> None:
        """Stop the marked demonstration at end_ns. The node goes on recording its steps stamped
        before end_ns that are still under way, for demonstration_grace s (or until the next
        start or episode), and then adds it."""
        marked = self._marked
        assert marked is not None  # a demonstration is running
        if marked.end_ns is None:
            marked.end_ns, marked.reason = end_ns, reason
        if marked.start_ns is None:
            self.get_logger().warning(f"demonstration {marked.demonstration_id} {reason} before "
                                      "its first step: nothing recorded")
            self._marked, self.demonstrating = None, False
            return
        if self._marked_timer is None:
            self._marked_timer = self.create_timer(self.demonstration_grace, self._finish_marked,
                                                   clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _finish_marked(self) -> None:
        if self._marked_timer is not None:
            self._marked_timer.cancel()
            self.destroy_timer(self._marked_timer)
            self._marked_timer = None
        marked, self._marked = self._marked, None
        self.demonstrating = False
        if marked is None:
            return
        assert marked.end_ns is not None  # stopped
        memory = self.learner.with_demonstration(marked.demonstration_id, marked.recorder, marked.end_ns)
        added = len(memory) - len(self.memory)
        if self._commit(memory):
            self._publish_mark(DemonstrationEvent.STOP, marked, added)
            self._publish_status()
            self.get_logger().info(f"demonstration {marked.demonstration_id} ({marked.reason}): "
                                   f"{added} datapoints added")

    def _publish_mark(self, event: int, marked: MarkedDemonstration, datapoints: int = 0) -> None:
        msg = DemonstrationEvent(event=event, demonstration_id=marked.demonstration_id,
                                 datapoints=datapoints, reason=marked.reason)
        assert marked.start_ns is not None  # its first step was taken
        set_time(msg.start_stamp, marked.start_ns)
        if marked.end_ns is not None:
            set_time(msg.end_stamp, marked.end_ns)
        self.demonstration_publisher.publish(msg)

    # Critique -----------------------------------------------------------------------------

    def _on_apply_critique(self, request: ApplyCritique.Request,
                           response: ApplyCritique.Response) -> ApplyCritique.Response:
        response.memory_revision = self.memory.revision
        try:
            advice = advice_of(list(request.operator_name), list(request.strength), len(request.steps))
            result = self.learner.critique(request.episode_id, list(request.steps), list(request.g),
                                           advice)
        except (CritiqueError, OperatorError) as error:
            response.success, response.message = False, str(error)
            return response
        if not self._commit(result.memory):
            response.success, response.message = False, f"could not save {self.memory_file}"
            return response
        self.learner.apply(result)
        self._publish_status()
        response.success = True
        bad = sum(g < 1.0 for g in request.g)
        response.message = (f"{bad} bad steps, {len(result.changes)} scaling factors raised, "
                            f"{len(result.advice_changes)} advised"
                            + (f", {len(result.pending)} operator steps for the next execution"
                               if result.pending else ""))
        response.memory_revision = result.memory.revision
        response.datapoint = [change.datapoint for change in result.changes]
        response.group = [change.group for change in result.changes]
        response.m_before = [change.m_before for change in result.changes]
        response.m_after = [change.m_after for change in result.changes]
        response.advised = [change.datapoint for change in result.advice_changes]
        response.kind = [change.kind for change in result.advice_changes]
        response.advice_before = [change.before for change in result.advice_changes]
        response.advice_after = [change.after for change in result.advice_changes]
        return response

    def _on_approve(self, request: Approve.Request, response: Approve.Response) -> Approve.Response:
        response.memory_revision = self.memory.revision
        try:
            memory = self.learner.approve(request.episode_id)
        except CritiqueError as error:
            response.success, response.message = False, str(error)
            return response
        added = len(memory) - len(self.memory)
        if not self._commit(memory):
            response.success, response.message = False, f"could not save {self.memory_file}"
            return response
        response.success = True
        response.datapoints = added
        response.message = f"episode {request.episode_id}: {response.datapoints} datapoints added"
        response.memory_revision = memory.revision
        approval = Approval(episode_id=request.episode_id, source=request.source,
                            datapoints=response.datapoints, memory_revision=memory.revision)
        approval.header.stamp = to_time(self.get_clock().now().nanoseconds)
        self.approval_publisher.publish(approval)
        self._publish_status()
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

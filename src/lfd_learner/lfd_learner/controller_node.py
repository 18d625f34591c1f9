"""A node that drives the base with a policy: what the learner node and the teacher node share.

Inputs: nav_msgs/Odometry on `odom`, geometry_msgs/PoseStamped of the ball on `ball`, and the
episodes on `lfd/episode`. Output: geometry_msgs/Twist (or TwistStamped) on `cmd_vel`.

When a control step is taken (parameter input_sync):
    exact   as soon as odometry and ball pose with the same stamp are in (the simulator, in real
            time or in lockstep, where the simulator waits for this step's command)
    latest  at every tick of a control_rate timer, on the newest inputs (a real base driver and
            a separate ball tracker)

Episodes (parameter follow_episodes): the node acts in the episodes whose phase is one of
drive_phases (and the learner records in its record_phases), on the inputs stamped from the
episode's start to its end, as episode_gate.py decides. With follow_episodes false the node
drives whenever it is enabled.

Safety: the node sends a zero command, at every control tick, while it should be driving and
the inputs of its last step (the older of their odometry and ball pose) are older than
input_timeout (in an episode, once its first step was taken); inputs that old are not driven
on. Messages that keep coming but make no step (stamps that never pair, a ball in a foreign
frame) therefore stop the robot too. On the wall clock an input's age is counted from its
arrival where its stamp is later (a sender's clock ahead of the node's). It sends a zero
command on every step while it is disabled (the parameter enabled, which the service ~/enable
sets: one state), has no policy, or its inputs give no finite observation; and one when it
stops driving with a command of its own in force (at the END of an episode it drove, or at the
first tick after, whatever episode events came or did not). Commands stay within the Table 1
limits.

Requests to its services (~/enable here, the learner's own) that arrive more than
request_lifespan s after they were sent are dropped unseen (their DDS lifespan): across a
network partition DDS resends a lost request when the link returns, long after its caller gave
up and told the person it failed; a late enable would make the robot drive again. The hosts'
clocks must agree to well within it (DDS judges the age by the sender's timestamp).

A person demonstrating (the learner's ~/demonstrate, attribute demonstrating) makes the node
record instead of drive, in an episode of any phase or, not following episodes, at any time;
it withdraws a command of its own in force as it does on leaving an episode it drove.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import ROSClock
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool

from lfd_learner.command import STOP, Command, control_period
from lfd_learner.controller import POSITION_LIMIT, Controller, InvalidObservation, Step
from lfd_learner.episode_gate import Episode, EpisodeGate, Role
from lfd_learner.inputs import BallPose, FrameError, Inputs, InputSync
from lfd_learner.inputs import Odometry as OdometryReading
from lfd_learner.messages import command_cdr, to_ns
from lfd_learner.nodes import COMMAND_QOS, EVENT_QOS, INPUT_QOS, log_info, request_qos
from lfd_learner.parameters import declare, declare_shared
from lfd_learner.publishing import HeldPublisher
from lfd_learner.serialized import ball_from_data, odometry_from_data
from lfd_msgs.msg import EpisodeEvent

_STRINGS = Parameter.Type.STRING_ARRAY


class ControllerNode(Node):
    """Subclasses set the policy (self.controller.policy) and may override the on_* hooks."""

    def __init__(self, node_name: str, *, drive_phases: list[str], record_phases: list[str]) -> None:
        super().__init__(node_name)
        rate, self.limits, self.stamped_cmd = declare_shared(self)
        self.dt = control_period(rate)
        sync = declare(self, "input_sync", "exact", "pair odometry and ball pose by equal stamps "
                       "(exact) or take the newest of each at every tick (latest)",
                       choices=("exact", "latest"))
        timeout = declare(self, "input_timeout", 2.0 / rate, "s: inputs older than this stop "
                          "the robot (default two control periods)", above=0.0)
        self.input_timeout_ns = round(timeout * 1e9)
        self.follow_episodes = declare(self, "follow_episodes", True,
                                       "act in the episodes of lfd/episode (false: always)")
        drive_phases = declare(self, "drive_phases", drive_phases,
                               "episode phases this node drives in", type_=_STRINGS)
        record_phases = declare(self, "record_phases", record_phases,
                                "episode phases this node records in", type_=_STRINGS)
        self.enabled = declare(self, "enabled", True, "drive (false: zero commands); the service "
                               "~/enable sets it too", apply=self._apply_enabled)
        self.position_limit = declare(self, "position_limit", POSITION_LIMIT, "m: positions "
                                      "farther from the odometry origin are refused as broken",
                                      above=0.0)
        lifespan = declare(self, "request_lifespan", 5.0, "s: a request to this node's services "
                           "older than this on arrival is dropped (at most its callers' timeouts)",
                           above=0.0)
        self.request_qos = request_qos(lifespan)  # of every service of the node
        self.demonstrating = False  # a person drives: record, whatever the episode's phase

        self.controller = Controller(None, self.limits, self.dt, position_limit=self.position_limit)
        self.sync = InputSync(exact=sync == "exact")
        self.gate = EpisodeGate(drive_phases, record_phases, self.input_timeout_ns,
                                follow=self.follow_episodes)
        self._acted_ns: int | None = None  # Inputs.oldest_ns of the last step driven
        self._stopped = False  # the last command sent was a stop for lack of inputs
        self._moving = False  # the last command sent was not a stop
        self._unseen_logged = False  # an episode it took no step of was logged

        self._cmd_type = TwistStamped if self.stamped_cmd else Twist
        self.cmd_publisher = HeldPublisher(self, self._cmd_type, "cmd_vel", COMMAND_QOS)
        self.create_subscription(EpisodeEvent, "lfd/episode", self._on_episode, EVENT_QOS)
        # Raw: the inputs are read from their bytes (messages.odometry_from_cdr), ten times faster
        # than rclpy builds the messages.
        self.create_subscription(Odometry, "odom", self._on_odometry, INPUT_QOS, raw=True)
        self.create_subscription(PoseStamped, "ball", self._on_ball, INPUT_QOS, raw=True)
        self.create_service(SetBool, "~/enable", self._on_enable, qos_profile=self.request_qos)
        self.create_timer(self.dt, self._on_tick)

    # Hooks --------------------------------------------------------------------------------

    def command_of(self, step: Step) -> Command:
        """What to send for a step: its command within the Table 1 limits."""
        return step.command

    def on_step(self, step: Step, episode: Episode | None) -> None:
        """A step was driven (its command already sent)."""

    def records(self, stamp_ns: int) -> bool:
        """Whether to observe and record the step of these inputs (called before observing)."""
        return True

    def on_observation(self, stamp_ns: int, observation: np.ndarray, episode: Episode | None) -> None:
        """A step to record was observed (in an episode of a record phase, or demonstrating)."""

    def on_episode_start(self, episode: Episode) -> None:
        """An episode started (after the controller was reset)."""

    def on_episode_end(self, episode: Episode) -> None:
        """The END event of the current episode arrived (its last inputs may still come)."""

    # Inputs -------------------------------------------------------------------------------

    def _on_odometry(self, data: bytes) -> None:
        self._take(self.sync.add_odometry, odometry_from_data(data))

    def _on_ball(self, data: bytes) -> None:
        self._take(self.sync.add_ball, ball_from_data(data))

    def _take(self, add: Callable[..., Inputs | None], item: BallPose | OdometryReading) -> None:
        inputs = self._paired(add, item, self._received_ns(item.stamp_ns))
        if inputs is not None:
            self._on_inputs(inputs)

    def _received_ns(self, stamp_ns: int) -> int | None:
        """When a message arrived, on the wall clock, for its freshness: a stamp from the future
        (a sender's clock that is off) must not hold the last command beyond input_timeout.
        None on sim time, where the clock comes from the simulator on a topic of its own and
        may legitimately lag the stamps it sends (a reset gap)."""
        clock = self.get_clock()
        if isinstance(clock, ROSClock) and clock.ros_time_is_active:
            return None
        now_ns = clock.now().nanoseconds
        if stamp_ns - now_ns > self.input_timeout_ns:
            self.get_logger().warning(
                f"an input is stamped {(stamp_ns - now_ns) / 1e9:.3f} s ahead of this node's "
                "clock: judging its age by its arrival", throttle_duration_sec=5.0)
        return now_ns

    def _paired(self, pairing: Callable[..., Inputs | None], *args: object) -> Inputs | None:
        """The inputs pairing(*args) completes, if any; None, and an error logged, for a ball in
        a frame the node cannot use (no step is taken on it)."""
        try:
            return pairing(*args)
        except FrameError as error:
            self.get_logger().error(str(error), throttle_duration_sec=1.0)
            return None

    @property
    def episode(self) -> Episode | None:
        return self.gate.episode

    def _on_inputs(self, inputs: Inputs) -> None:
        role, episode = self.gate.admit(inputs, self.demonstrating)
        if role is not Role.IDLE:
            self._act(inputs, episode, role)

    def _act(self, inputs: Inputs, episode: Episode | None, role: Role) -> None:
        if role is Role.RECORD:
            if not self.records(inputs.stamp_ns):
                return
            try:
                observation = self.controller.observe(inputs.robot, inputs.ball_x, inputs.ball_y)
            except InvalidObservation as error:
                self.get_logger().error(f"not recording this step: {error}", throttle_duration_sec=1.0)
                return
            self.on_observation(inputs.stamp_ns, observation, episode)
            return
        if self._stale(inputs.oldest_ns, self.get_clock().now().nanoseconds):
            return  # e.g. a backlog after a stall: not to drive on (the control tick stops the robot)
        self._acted_ns = inputs.oldest_ns
        self._stopped = False
        if not self.enabled or self.controller.policy is None:
            self.controller.interrupt()
            self.send(STOP, inputs.stamp_ns)
            return
        try:
            step = self.controller.step(inputs.stamp_ns, inputs.robot, inputs.ball_x, inputs.ball_y)
        except InvalidObservation as error:
            self.get_logger().error(f"stopping: {error}", throttle_duration_sec=1.0)
            self.send(STOP, inputs.stamp_ns)
            return
        self.send(self.command_of(step), inputs.stamp_ns)
        self.on_step(step, episode)

    def send(self, command: Command, stamp_ns: int) -> None:
        # As bytes (messages.command_cdr), faster than rclpy turns message classes into them.
        self.cmd_publisher.publish(command_cdr(command, stamp_ns, "base_link") if self.stamped_cmd
                                   else command_cdr(command))
        self._moving = command != STOP

    # Episodes -----------------------------------------------------------------------------

    def _on_episode(self, msg: EpisodeEvent) -> None:
        if not self.follow_episodes:
            return  # it drives whenever enabled; an episode's START must not reset it mid-drive
        if msg.event == EpisodeEvent.START:
            episode, pending = self.gate.on_start(msg.episode_id, msg.phase, to_ns(msg.start_stamp))
            self.controller.reset()
            self.on_episode_start(episode)
            self._acted_ns = None
            for inputs in pending:
                self._on_inputs(inputs)
            return
        end_ns = to_ns(msg.end_stamp)
        ended = self.gate.on_end(msg.episode_id, end_ns, msg.outcome, msg.steps)
        if ended is None:
            return
        if not ended.begun and not self._unseen_logged:
            # The history of lfd/episode (transient local) that a node joining a running graph
            # gets: one line, not one per episode.
            self._unseen_logged = True
            self.get_logger().info(f"episode {ended.episode_id} ended before this node took a step "
                                   "of it: episodes it did not see run (the lfd/episode history of "
                                   "a running graph it joined) are passed over")
        if self._moving:
            # Stamped as the episode's last state, which no command answers: a stop stamped
            # with the node's clock, when that lags, would count as the last step's command
            # (a recorded demonstration's, demonstration.py).
            self._withdraw(end_ns)
        self.on_episode_end(ended)

    def _driving(self) -> bool:
        return self.gate.active_role(self.demonstrating) is Role.DRIVE

    # Control timer ------------------------------------------------------------------------

    def _on_tick(self) -> None:
        role = self.gate.active_role(self.demonstrating)
        if role is None:
            return
        if not self.sync.exact:
            # Through the episode's window like exact steps: the first tick of an episode must
            # not act on the newest inputs of the one before.
            inputs = self._paired(self.sync.latest)
            if inputs is not None:
                self._on_inputs(inputs)
        now_ns = self.get_clock().now().nanoseconds
        if role is Role.DRIVE and (self.episode is None or self.episode.begun):  # None: not following
            if self._stale(self._acted_ns, now_ns):
                self._stop_stale(now_ns)
        elif self._moving:
            # A command of ours is in force while we no longer drive (an END that never came,
            # a START without the END of the episode before, a record phase).
            self._withdraw(now_ns)

    def _stale(self, inputs_ns: int | None, now_ns: int) -> bool:
        """Inputs of this stamp (None: none yet) are too old to drive on. Judged by the steps
        taken, not the messages received: odometry and ball poses that keep coming but never
        make a step (stamps that do not pair, a ball in a foreign frame) go stale too."""
        return inputs_ns is None or now_ns - inputs_ns > self.input_timeout_ns

    def _stop_stale(self, stamp_ns: int) -> None:
        if not self._stopped:
            self.get_logger().warning("inputs are stale: stopping the robot")
        self._stopped = True
        self.controller.interrupt()
        self.send(STOP, stamp_ns)

    def _withdraw(self, stamp_ns: int) -> None:
        """Stop the robot on leaving an episode the node drove: its last command must not stay
        in force (a base driver holds it until its own timeout)."""
        log_info(self, "no longer driving: stopping the robot")
        self.controller.interrupt()
        self.send(STOP, stamp_ns)

    def _apply_enabled(self, enabled: bool) -> None:
        """The parameter enabled and the service ~/enable are one state: either sets it, and a
        node disabled while it drives stops the robot."""
        self.enabled = enabled
        if not enabled:
            self.controller.interrupt()
            if self._driving():
                self.send(STOP, self.get_clock().now().nanoseconds)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        result = self.set_parameters([Parameter("enabled", value=bool(request.data))])[0]
        response.success = result.successful
        response.message = (result.reason if not result.successful else
                            "enabled" if request.data else "disabled: sending zero commands")
        return response


"""The simulator node: the world of world.py on the ROS graph, in place of a real base driver.

Publishes, at every control step: nav_msgs/Odometry on `odom` (frame odom -> base_link, REP-105)
and the ball's geometry_msgs/PoseStamped on `ball` (odom frame); lfd_msgs/EpisodeEvent on
`lfd/episode` at every start and end. Takes geometry_msgs/Twist (or TwistStamped, parameter
stamped_cmd) on `cmd_vel`. Serves ~/reset (lfd_msgs/srv/Reset) to start an episode.

Clock modes (parameter clock_mode):
    realtime  a wall-clock timer steps the world at control_rate, with the latest command
              (dropped after cmd_timeout, as a base driver's watchdog does)
    lockstep  the node publishes /clock; after each state it waits for the command of that step
              (with stamped_cmd, one stamped with the state's stamp) and steps as soon as it
              arrives, or after lockstep_timeout s of wall time with the command it holds.
              Deterministic, and as fast as the controller answers.

Bad input never breaks the world: a command that is not finite is taken as a stop (and logged),
speeds beyond the limits are clamped by the low-level controller, a command between episodes is
ignored, and a reset to an unknown phase, set or index, or an invalid initial condition, is
refused with the reason.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, replace
from typing import Any

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from lfd_learner.command import STOP, Command
from lfd_learner.messages import clock_cdr, odometry_cdr, point_pose_cdr, to_time
from lfd_learner.nodes import (
    COMMAND_QOS,
    EVENT_QOS,
    STATE_LOCKSTEP_QOS,
    STATE_REALTIME_QOS,
    log_info,
    spin,
)
from lfd_learner.parameter_file import installed_config
from lfd_learner.parameters import declare, declare_shared, path_parameter
from lfd_learner.publishing import HeldPublisher
from lfd_learner.serialized import command_from_data
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from lfd_msgs.msg import EpisodeEvent
from lfd_msgs.srv import Reset
from lfd_sim import initial_conditions
from lfd_sim.dynamics import BallState, RobotState
from lfd_sim.messages import episode_event_msg, initial_condition_from_msg, initial_condition_msg
from lfd_sim.world import (
    EpisodeInfo,
    InitialCondition,
    InvalidInitialCondition,
    Outcome,
    World,
    WorldConfig,
    WorldState,
)

PHASES = ("train", "critique", "test", "teacher")
_IDLE_CLOCK_PERIOD = 0.1  # s of wall time
_IGNORED_LOG_PERIOD = 5.0  # s of wall time between warnings of commands outside episodes
RESTING = RobotState(0.0, 0.0, 0.0, 0.0, 0.0)  # the robot before the first episode: the odom origin
# Beside declare_shared's; WorldConfig checks how they fit together.
_WORLD_PARAMETERS: dict[str, tuple[float, str, dict[str, Any]]] = {
    "alpha": (0.99, "Eq. 7: the ball's velocity decays by this once per step",
              {"at_least": 0.0, "at_most": 1.0}),
    "ball_speed_max": (2.5, "m/s: initial ball speeds above this are refused", {"above": 0.0}),
    "x_min": (0.0, "m: the world's bounds, in the odom frame", {}),
    "x_max": (5.0, "m", {}),
    "y_min": (-5.0, "m", {}),
    "y_max": (5.0, "m", {}),
    "success_distance": (0.3, "m: success when the robot comes this close to the ball",
                         {"above": 0.0}),
    "time_limit": (6.0, "s: failure when an episode lasts this long", {"above": 0.0}),
}


class SimulatorNode(Node):
    def __init__(self) -> None:
        super().__init__("simulator")
        rate, limits, self.stamped_cmd = declare_shared(self)
        parameters = {name: declare(self, name, default, description, **bound)
                      for name, (default, description, bound) in _WORLD_PARAMETERS.items()}
        self.config = WorldConfig.from_parameters(
            {**parameters, **asdict(limits), "control_rate": rate})
        self.dt_ns = round(self.config.dt * 1e9)
        self.world = World(self.config)
        declare(self, "initial_conditions", str(installed_config("initial_conditions.csv")),
                "the stored initial-condition sets (CSV)")
        sets_file = path_parameter(self, "initial_conditions")
        self.sets = initial_conditions.load(sets_file)
        self.clock_mode = declare(self, "clock_mode", "realtime", "step on the wall clock "
                                  "(realtime) or at each command, publishing /clock (lockstep)",
                                  choices=("realtime", "lockstep"))
        self.lockstep = self.clock_mode == "lockstep"
        self.lockstep_timeout = declare(self, "lockstep_timeout", 1.0, "s of wall time to wait "
                                        "for a step's command in lockstep", above=0.0)
        self._apply_cmd_timeout(declare(self, "cmd_timeout", 0.5, "s: a command older than this "
                                        "is dropped in real time", above=0.0,
                                        apply=self._apply_cmd_timeout))
        self.reset_gap_ns = round(declare(self, "reset_gap", 1.0, "s of sim time between one "
                                          "episode's end and the next one's start", above=0.0) * 1e9)
        # REP-105: odom -> base_link
        self.odom_frame = declare(self, "odom_frame", "odom", "frame of odometry and ball poses")
        self.base_frame = declare(self, "base_frame", "base_link", "the robot's frame")

        self.episode: EpisodeInfo | None = None
        self._next_episode_id = 1
        # lockstep: the simulated clock. It starts one reset gap after 0, which ROS reads as
        # "no time yet" (a recorder on sim time waits for a time to start).
        self._time_ns = self.reset_gap_ns
        self._stamp_ns = 0  # stamp of the state last published
        self._command = STOP
        self._command_ns: int | None = None  # when the held command arrived (node clock)
        self._fresh_command = False  # lockstep: the current step's command has arrived
        self._ignored_logged = -math.inf  # when a command outside episodes was last logged (steady s)

        # In lockstep every subscriber gets every state, however far behind it is; in real
        # time, like a base driver, the newest states.
        state_qos = STATE_LOCKSTEP_QOS if self.lockstep else STATE_REALTIME_QOS
        self.odom_publisher = HeldPublisher(self, Odometry, "odom", state_qos)
        self.ball_publisher = HeldPublisher(self, PoseStamped, "ball", state_qos)
        self.episode_publisher = self.create_publisher(EpisodeEvent, "lfd/episode", EVENT_QOS)
        # Raw: a command is read from its bytes (lfd_learner.messages), faster than rclpy builds it.
        self.create_subscription(TwistStamped if self.stamped_cmd else Twist, "cmd_vel",
                                 self._on_command, COMMAND_QOS, raw=True)
        self.create_service(Reset, "~/reset", self._on_reset)
        if self.lockstep:
            self.clock_publisher = HeldPublisher(self, Clock, "/clock", state_qos)
            self._publish_clock()
            # Between steps the clock stands still; say what time it is to nodes that join then.
            self.create_timer(_IDLE_CLOCK_PERIOD, self._publish_clock)
            self._watchdog = self.create_timer(self.lockstep_timeout, self._on_lockstep_timeout)
            self._watchdog.cancel()
        else:
            self.create_timer(self.config.dt, self._on_tick)

    def _apply_cmd_timeout(self, seconds: float) -> None:
        self.cmd_timeout_ns = round(seconds * 1e9)

    def now_ns(self) -> int:
        return self._time_ns if self.lockstep else self.get_clock().now().nanoseconds

    # Commands -----------------------------------------------------------------------------

    def _on_command(self, data: bytes) -> None:
        stamp_ns, command = command_from_data(data, self.stamped_cmd)
        if self.episode is None:
            # A driver's stop at an episode's end is what it should send; its answer to the
            # episode's last state comes after the END. Throttled here, as rclpy's own throttle
            # first works out its caller from the stack, a third of a millisecond or more a call.
            now = time.monotonic()
            if command != STOP and now >= self._ignored_logged + _IGNORED_LOG_PERIOD:
                self._ignored_logged = now
                self.get_logger().warning("no episode is running: command ignored (call ~/reset)")
            return
        if self.lockstep:
            if self.stamped_cmd and stamp_ns != self._stamp_ns:
                return  # a command for another step than the current one
            if self._fresh_command:
                return  # this step already has its command
            self._command = self._checked(command)
            self._fresh_command = True
            self._advance()
        else:
            self._command = self._checked(command)
            self._command_ns = self.get_clock().now().nanoseconds

    def _checked(self, command: Command) -> Command:
        """The command to take: a stop in place of one that is not finite (checked only for
        commands that are taken, so that the log names no ignored one)."""
        if command.is_finite():
            return command
        self.get_logger().error(f"command {command} is not finite: taken as a stop",
                                throttle_duration_sec=1.0)
        return STOP

    def _on_tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.episode is None:
            self._publish_rest(now)
            return
        if self._command_ns is None or now - self._command_ns > self.cmd_timeout_ns:
            self._command = STOP
        self._step(self._command, now)

    def _on_lockstep_timeout(self) -> None:
        if self.odom_publisher.held or self.ball_publisher.held:
            return  # the state has not gone out: no controller could have answered it yet
        if self.episode is not None and not self._fresh_command:
            self.get_logger().warning(
                f"no command for step at t={self._stamp_ns / 1e9:.3f} s after "
                f"{self.lockstep_timeout} s: holding the last command")
            self._fresh_command = True
            self._advance()

    def _advance(self) -> None:
        self._time_ns += self.dt_ns
        self._step(self._command, self._time_ns)

    def _step(self, command: Command, stamp_ns: int) -> None:
        state, outcome = self.world.step(command)
        self._publish_state(state, stamp_ns)
        if outcome is not Outcome.NONE:
            self._end(outcome)
        elif self.lockstep:
            self._await_command()

    def _await_command(self) -> None:
        self._fresh_command = False
        self._watchdog.reset()

    # Episodes -----------------------------------------------------------------------------

    def _on_reset(self, request: Reset.Request, response: Reset.Response) -> Reset.Response:
        try:
            initial = self._initial_condition(request)
            self.world.check(initial)
        except (initial_conditions.InitialConditionsError, InvalidInitialCondition) as error:
            response.success, response.message = False, str(error)
            return response
        if self.episode is not None:
            self._end(Outcome.ABORTED)
        if self.lockstep:
            self._time_ns += self.reset_gap_ns
        start_ns = self.now_ns()
        state = self.world.reset(initial)
        self.episode = EpisodeInfo(self._next_episode_id, request.phase, initial, start_ns)
        self._next_episode_id += 1
        self._command, self._command_ns = STOP, None
        self.episode_publisher.publish(self._event())
        self._publish_state(state, start_ns)
        if self.lockstep:
            self._await_command()
        response.success = True
        response.message = f"episode {self.episode.episode_id} started"
        response.episode_id = self.episode.episode_id
        response.initial_condition = initial_condition_msg(initial)
        response.start_stamp = to_time(start_ns)
        return response

    def _initial_condition(self, request: Reset.Request) -> InitialCondition:
        if request.phase not in PHASES:
            raise InvalidInitialCondition(f"unknown phase {request.phase!r}; phases are {', '.join(PHASES)}")
        if request.set:
            return initial_conditions.lookup(self.sets, request.set, request.index)
        return initial_condition_from_msg(request.initial_condition)

    def _end(self, outcome: Outcome) -> None:
        assert self.episode is not None and self.world.state is not None  # an episode runs
        self.episode_publisher.publish(self._event(outcome))
        log_info(self, f"episode {self.episode.episode_id} ({self.episode.phase}): "
                       f"{outcome.name.lower()} after {self.world.state.step} steps")
        self.episode = None
        if self.lockstep:
            self._watchdog.cancel()

    def _event(self, outcome: Outcome | None = None) -> EpisodeEvent:
        """The running episode's START event, or (given its outcome) its END event at the state
        last published."""
        assert self.episode is not None and self.world.state is not None  # an episode runs
        if outcome is None:
            return episode_event_msg(self.episode)
        return episode_event_msg(replace(self.episode, end_ns=self._stamp_ns, outcome=outcome,
                                         steps=self.world.state.step))

    def _publish_state(self, state: WorldState, stamp_ns: int) -> None:
        self._stamp_ns = stamp_ns
        if self.lockstep:
            self._publish_clock()
        self._publish_robot(state.robot, stamp_ns)
        self._publish_ball(state.ball, stamp_ns)

    def _publish_rest(self, stamp_ns: int) -> None:
        """Between episodes in real time, like a base driver at rest: the robot's pose (at the
        origin before the first episode) with a zero twist, and the ball where it lies (none
        before the first episode). In lockstep the clock stands still between episodes, and a
        state stamped again with the last one's stamp would be taken for it: none is sent."""
        state = self.world.state
        self._publish_robot(RESTING if state is None else replace(state.robot, v=0.0, omega=0.0),
                            stamp_ns)
        if state is not None:
            self._publish_ball(state.ball, stamp_ns)

    # The messages as bytes (lfd_learner.messages), faster than rclpy turns message classes
    # into them.

    def _publish_robot(self, robot: RobotState, stamp_ns: int) -> None:
        """Odometry, the twist in base_link."""
        self.odom_publisher.publish(odometry_cdr(stamp_ns, self.odom_frame, self.base_frame, robot.x,
                                                 robot.y, robot.theta, robot.v, robot.omega))

    def _publish_ball(self, ball: BallState, stamp_ns: int) -> None:
        self.ball_publisher.publish(point_pose_cdr(stamp_ns, self.odom_frame, ball.x, ball.y))

    def _publish_clock(self) -> None:
        self.clock_publisher.publish(clock_cdr(self._time_ns))


def main(args: list[str] | None = None) -> None:
    spin(SimulatorNode, args)


if __name__ == "__main__":
    main()

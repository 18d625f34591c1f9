"""Conversions between the simulator's plain types and lfd_msgs messages (no node), shared by the
simulator and the critic."""

from __future__ import annotations

from lfd_learner.messages import to_time

from lfd_msgs.msg import EpisodeEvent
from lfd_msgs.msg import InitialCondition as InitialConditionMsg
from lfd_sim.world import InitialCondition, Outcome


def initial_condition_msg(initial: InitialCondition) -> InitialConditionMsg:
    return InitialConditionMsg(
        set=initial.set, index=initial.index, ball_x=initial.ball_x, ball_y=initial.ball_y,
        ball_vx=initial.ball_vx, ball_vy=initial.ball_vy, robot_x=initial.robot_x,
        robot_y=initial.robot_y, robot_theta=initial.robot_theta)


def initial_condition_from_msg(msg: InitialConditionMsg) -> InitialCondition:
    return InitialCondition(msg.ball_x, msg.ball_y, msg.ball_vx, msg.ball_vy, msg.robot_x,
                            msg.robot_y, msg.robot_theta, msg.set, msg.index)


def episode_event_msg(episode_id: int, phase: str, initial: InitialCondition, start_ns: int,
                      end_ns: int | None = None, outcome: Outcome = Outcome.NONE,
                      steps: int = 0) -> EpisodeEvent:
    """The START event of an episode (end_ns None), or its END event."""
    msg = EpisodeEvent()
    msg.event = EpisodeEvent.START if end_ns is None else EpisodeEvent.END
    msg.episode_id = episode_id
    msg.phase = phase
    msg.initial_condition = initial_condition_msg(initial)
    msg.outcome = int(outcome)
    msg.start_stamp = to_time(start_ns)
    if end_ns is not None:
        msg.end_stamp = to_time(end_ns)
    msg.steps = steps
    return msg

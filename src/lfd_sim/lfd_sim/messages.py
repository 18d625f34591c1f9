"""Conversions between the simulator's plain types and lfd_msgs messages (no node), shared by the
simulator and the critic."""

from __future__ import annotations

from lfd_learner.messages import to_ns, to_time

from lfd_msgs.msg import EpisodeEvent
from lfd_msgs.msg import InitialCondition as InitialConditionMsg
from lfd_sim.world import EpisodeInfo, InitialCondition, Outcome


def initial_condition_msg(initial: InitialCondition) -> InitialConditionMsg:
    return InitialConditionMsg(
        set=initial.set, index=initial.index, ball_x=initial.ball_x, ball_y=initial.ball_y,
        ball_vx=initial.ball_vx, ball_vy=initial.ball_vy, robot_x=initial.robot_x,
        robot_y=initial.robot_y, robot_theta=initial.robot_theta)


def initial_condition_from_msg(msg: InitialConditionMsg) -> InitialCondition:
    return InitialCondition(msg.ball_x, msg.ball_y, msg.ball_vx, msg.ball_vy, msg.robot_x,
                            msg.robot_y, msg.robot_theta, msg.set, msg.index)


def episode_event_msg(info: EpisodeInfo) -> EpisodeEvent:
    """The START event of a running episode (end_ns None), the END event of one that ended."""
    msg = EpisodeEvent()
    msg.event = EpisodeEvent.START if info.end_ns is None else EpisodeEvent.END
    msg.episode_id = info.episode_id
    msg.phase = info.phase
    msg.initial_condition = initial_condition_msg(info.initial)
    msg.outcome = int(info.outcome)
    msg.start_stamp = to_time(info.start_ns)
    if info.end_ns is not None:
        msg.end_stamp = to_time(info.end_ns)
    msg.steps = info.steps
    return msg


def episode_info_from_msg(msg: EpisodeEvent) -> EpisodeInfo:
    end = to_ns(msg.end_stamp) if msg.event == EpisodeEvent.END else None
    return EpisodeInfo(msg.episode_id, msg.phase, initial_condition_from_msg(msg.initial_condition),
                       to_ns(msg.start_stamp), end, Outcome(msg.outcome), msg.steps)

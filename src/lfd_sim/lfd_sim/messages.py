"""Conversions between the simulator's plain types and lfd_msgs messages (no node), shared by the
simulator and the critic."""

from __future__ import annotations

from lfd_learner.messages import CdrWriter, cdr_array, cdr_stamp, cdr_string, cdr_text, to_ns, to_time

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


def episode_info_at(data: bytes, order: str, offset: int) -> tuple[EpisodeInfo, int]:
    """episode_info_from_msg of a serialized EpisodeEvent at offset of plain CDR data (byte order
    as lfd_learner.messages.cdr_byte_order gives it), and the offset after it."""
    (event,), offset = cdr_array(data, order, offset, "B", 1)
    (episode_id,), offset = cdr_array(data, order, offset, "I", 1)
    phase, offset = cdr_string(data, order, offset)
    condition_set, offset = cdr_string(data, order, offset)
    (index,), offset = cdr_array(data, order, offset, "I", 1)
    (ball_x, ball_y, ball_vx, ball_vy, robot_x, robot_y, robot_theta), offset = \
        cdr_array(data, order, offset, "d", 7)
    (outcome,), offset = cdr_array(data, order, offset, "B", 1)
    start_ns, offset = cdr_stamp(data, order, offset)
    end_ns, offset = cdr_stamp(data, order, offset)
    (steps,), offset = cdr_array(data, order, offset, "I", 1)
    initial = InitialCondition(ball_x, ball_y, ball_vx, ball_vy, robot_x, robot_y, robot_theta,
                               condition_set, index)
    info = EpisodeInfo(episode_id, phase, initial, start_ns, end_ns if event == EpisodeEvent.END else None,
                       Outcome(outcome), steps)
    return info, offset


def write_episode_event(writer: CdrWriter, info: EpisodeInfo) -> None:
    """episode_event_msg(info), within a message."""
    initial = info.initial
    phase, condition_set = cdr_text(info.phase), cdr_text(initial.set)
    end = (0, 0) if info.end_ns is None else divmod(info.end_ns, 1_000_000_000)
    writer.write((("B", 1), ("I", 1), ("s", phase[0]), ("s", condition_set[0]), ("I", 1), ("d", 7),
                  ("B", 1), ("i", 1), ("I", 1), ("i", 1), ("I", 1), ("I", 1)),
                 EpisodeEvent.START if info.end_ns is None else EpisodeEvent.END, info.episode_id,
                 *phase, *condition_set, initial.index, initial.ball_x,
                 initial.ball_y, initial.ball_vx, initial.ball_vy, initial.robot_x, initial.robot_y,
                 initial.robot_theta, int(info.outcome), *divmod(info.start_ns, 1_000_000_000), *end,
                 info.steps)

"""A control step's inputs, paired from the robot's odometry and the ball's pose.

Two ways of pairing:
    exact   the odometry and the ball pose that carry the same stamp make one step (a simulator,
            or any source that stamps both from one clock); each stamp is used once.
    latest  the newest odometry and ball pose, whenever the caller's control timer asks, once
            per odometry: a tick with no new odometry takes no step, as a second step on the
            same robot state would observe zero motion.

The ball pose may be given in the odometry's frame (its header.frame_id, e.g. odom: a global
tracker or the simulator) or in the robot's (its child_frame_id, e.g. base_link: a tracker on
the robot), and is then moved into the odometry frame with the robot's pose of the same step.
Any other frame is refused: a wrong observation is worse than none.
"""

from __future__ import annotations

from dataclasses import dataclass

from lfd_learner.errors import LfdLearnerError
from lfd_learner.geometry import Pose2D, to_odom


@dataclass(frozen=True)
class Inputs:
    """What one control step acts on, in the odometry frame."""

    stamp_ns: int  # the odometry's
    robot: Pose2D
    ball_x: float
    ball_y: float
    # How fresh the step is: the older of the odometry's and the ball pose's times, each its
    # stamp, or its arrival where that came first (a stamp from the future must not make a step
    # look fresh).
    oldest_ns: int


@dataclass(frozen=True)
class Odometry:
    stamp_ns: int
    frame_id: str
    child_frame_id: str
    pose: Pose2D


@dataclass(frozen=True)
class BallPose:
    stamp_ns: int
    frame_id: str
    x: float
    y: float


class FrameError(LfdLearnerError, ValueError):
    """The ball pose is in a frame that is neither the odometry's nor the robot's."""


def pair(odometry: Odometry, ball: BallPose, odometry_ns: int | None = None,
         ball_ns: int | None = None) -> Inputs:
    """The inputs of one step; odometry_ns and ball_ns, where given, are when each arrived.

    Raises:
        FrameError: the ball's frame is neither odometry.frame_id nor odometry.child_frame_id.
    """
    if ball.frame_id == odometry.frame_id:
        x, y = ball.x, ball.y
    elif ball.frame_id == odometry.child_frame_id:
        x, y = to_odom(odometry.pose, ball.x, ball.y)
    else:
        raise FrameError(
            f"ball pose is in frame {ball.frame_id!r}; expected the odometry frame "
            f"{odometry.frame_id!r} or the robot frame {odometry.child_frame_id!r}")
    times = [odometry.stamp_ns, ball.stamp_ns] + [t for t in (odometry_ns, ball_ns) if t is not None]
    return Inputs(odometry.stamp_ns, odometry.pose, x, y, min(times))


_UNPAIRED = 64  # exact mode: unpaired messages kept per input


class InputSync:
    """Collects odometry and ball poses as they arrive, and hands out complete steps.

    received_ns, where the caller gives it, is when a message arrived on a clock of the stamps'
    kind (the node's wall clock): a stamp later than that counts as its arrival in the step's
    freshness (Inputs.oldest_ns)."""

    def __init__(self, exact: bool) -> None:
        self.exact = exact
        self._odometry: dict[int, tuple[Odometry, int | None]] = {}
        self._balls: dict[int, tuple[BallPose, int | None]] = {}
        self._last_ns = -1  # stamp of the last step handed out

    def add_odometry(self, odometry: Odometry, received_ns: int | None = None) -> Inputs | None:
        """Keep it; in exact mode, the step it completes, if any."""
        return self._keep(self._odometry, odometry.stamp_ns, (odometry, received_ns))

    def add_ball(self, ball: BallPose, received_ns: int | None = None) -> Inputs | None:
        """Keep it; in exact mode, the step it completes, if any."""
        return self._keep(self._balls, ball.stamp_ns, (ball, received_ns))

    def latest(self) -> Inputs | None:
        """The newest odometry with the newest ball pose (None until both arrived, and until
        odometry newer than the last step's arrives).

        Raises:
            FrameError: as pair(); that odometry is used up all the same.
        """
        if self.exact or not (self._odometry and self._balls):
            return None
        stamp_ns = max(self._odometry)
        if stamp_ns <= self._last_ns:
            return None
        self._last_ns = stamp_ns
        return self._pair(self._odometry[stamp_ns], self._balls[max(self._balls)])

    @staticmethod
    def _pair(odometry: tuple[Odometry, int | None], ball: tuple[BallPose, int | None]) -> Inputs:
        return pair(odometry[0], ball[0], odometry[1], ball[1])

    def _keep(self, store: dict, stamp_ns: int, item: tuple) -> Inputs | None:
        if not self.exact:
            if not store or stamp_ns >= max(store):
                store.clear()
                store[stamp_ns] = item
            return None
        if stamp_ns <= self._last_ns:
            return None
        store[stamp_ns] = item
        odometry, ball = self._odometry.get(stamp_ns), self._balls.get(stamp_ns)
        if odometry is None or ball is None:
            while len(store) > _UNPAIRED:
                del store[min(store)]
            return None
        self._last_ns = stamp_ns
        for pending in (self._odometry, self._balls):
            for stamp in [s for s in pending if s <= stamp_ns]:
                del pending[stamp]
        return self._pair(odometry, ball)

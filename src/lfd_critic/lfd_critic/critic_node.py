"""The critic node: records the episodes, and applies a teacher's critique of one to the learner
(paper sections 4.2 and 6.2-6.4; the teacher is a person with `teach`, or the automated critic
through the same service).

Subscribes (reliable, deep queues, so that a lockstep run at hundreds of steps per second loses
nothing): lfd/episode (transient local, as published), odom, ball and lfd/decision; the records
are built as in episode.py.

Serves:
    ~/list_episodes  the most recent episodes (lfd_msgs/srv/ListEpisodes)
    ~/get_episode    one complete episode: the paths (nav_msgs/Path), the decisions, the labels
    ~/critique       labelled time ranges of an episode (lfd_msgs/srv/Critique), mapped onto its
                     decision steps (ranges.py) and sent, as per-step labels, to the learner's
                     apply_critique (parameter learner_service). The answer says what was
                     applied. A critique the learner accepted is appended to the log (parameter
                     critique_log, critique_log.py) and published on lfd/critique (reliable,
                     transient local, depth 100) for recordings. A refused one (unknown or
                     unfinished episode, bad ranges, no learner answering within
                     learner_timeout, the learner refusing) changes nothing: not logged, not
                     published, and the learner is not called unless the ranges were valid.

Publishes each episode of publish_phases once it is complete on lfd/episode_record
(lfd_msgs/EpisodeRecord, what get_episode answers without the labels; reliable, transient local,
depth 10), written as CDR bytes (messages.episode_record_cdr): the experiment reads its records
there.

Restarts. Each episode, once complete, is kept in episode_dir (episode_archive.py), and again
with its labels after each critique; a critic that starts reads them back, so that it serves,
draws and takes critiques of the episodes it had before a crash (the learner must still hold
their traces: it keeps those of its last traces_kept drives while it runs). An episode running
when the critic stopped is not complete, and is refused as such.

Executors. The critique callback waits for the learner's answer. The node's own callbacks run
on the events executor (lfd_learner.nodes.spin), which drains messages about five
times as fast as rclpy's MultiThreadedExecutor (bench/bench_critic.py: about 4600 against 800
Odometry/s on this project's machines; the node takes in about 1100 steps/s, where a lockstep
graph runs a few hundred). That executor runs async service callbacks not at all in Jazzy, and
a blocking wait in a callback deadlocks a single-threaded executor that would also have to
deliver the answer; so the learner client lives on a node of its own, spun by a
SingleThreadedExecutor in a thread of its own, and the critique callback blocks on that answer
(within learner_timeout) while that thread receives it. Other callbacks wait meanwhile; the
deep queues hold their messages.

The per-step messages (odom, ball, lfd/decision) are not the executor's: the node takes them
from its inbox (lfd_learner/inbox.py) in batches, every take_period s of wall time between the
executor's callbacks, and before answering get_episode or critique, so that an answer counts
everything that came before the request. A wake-up of the executor per message cost the node
more than it did with the message (bench/bench_experiment.py).
"""

from __future__ import annotations

import contextlib
import threading
import time
from datetime import UTC, datetime

from geometry_msgs.msg import PoseStamped
from lfd_learner.inbox import Inbox
from lfd_learner.learner import NOT_ENDED
from lfd_learner.messages import to_time
from lfd_learner.nodes import EVENT_QOS, IDLE_TAKE_PERIOD, RECORD_QOS, log_info, spin
from lfd_learner.operators import Advice
from lfd_learner.parameters import declare, path_parameter
from lfd_learner.serialized import ball_from_data, decision_from_data, odometry_from_data
from lfd_sim.messages import episode_event_msg, episode_info_from_msg
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from lfd_critic.critique_log import CritiqueEntry, CritiqueLog
from lfd_critic.episode import DECISION_PHASES, EpisodeError, EpisodeRecord, EpisodeStore
from lfd_critic.episode_archive import ArchivedEpisode, EpisodeArchive
from lfd_critic.errors import LfdCriticError
from lfd_critic.messages import (
    episode_record_cdr,
    fill_get_episode,
    operator_fields,
    range_from_msg,
)
from lfd_critic.ranges import RangeError, critiqued_steps, undecided_in_ranges
from lfd_msgs.msg import Critique as CritiqueMsg
from lfd_msgs.msg import Decision, EpisodeEvent
from lfd_msgs.msg import EpisodeRecord as EpisodeRecordMsg
from lfd_msgs.srv import ApplyCritique, Critique, GetEpisode, ListEpisodes


class LearnerCallError(LfdCriticError, RuntimeError):
    """The learner did not answer, or refused the critique."""


class LearnerClient:
    """A blocking call of the learner's apply_critique that is safe inside a callback: the
    client is on a node of its own, spun in a thread of its own (module docstring)."""

    def __init__(self, parent: Node, service: str) -> None:
        self.node = Node(f"_{parent.get_name()}_learner_client", namespace=parent.get_namespace(),
                         context=parent.context, use_global_arguments=False,
                         start_parameter_services=False)
        self.client = self.node.create_client(ApplyCritique, service)
        self.executor = SingleThreadedExecutor(context=parent.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name="learner_client", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        with contextlib.suppress(ExternalShutdownException):
            self.executor.spin()

    def call(self, request: ApplyCritique.Request, timeout: float) -> ApplyCritique.Response:
        """The learner's answer. The critic has the episode's END when it asks (its record is
        complete); a learner that has not taken that END yet (a busy machine: it comes on its own
        topic) refuses as not ended, and is asked again until it has, within timeout.

        Raises:
            LearnerCallError: no learner serves the service, or none answered within timeout s.
        """
        deadline = time.monotonic() + timeout
        if not self.client.wait_for_service(timeout_sec=timeout):
            raise LearnerCallError(f"no learner answers {self.client.srv_name} (waited {timeout:g} s): "
                               "nothing was applied")
        while True:
            answered = threading.Event()
            future = self.client.call_async(request)
            future.add_done_callback(lambda _, answered=answered: answered.set())
            if not answered.wait(max(0.0, deadline - time.monotonic())):
                self.client.remove_pending_request(future)
                raise LearnerCallError(f"the learner did not answer {self.client.srv_name} within "
                                   f"{timeout:g} s: the critique was not logged, but the learner "
                                   "may still apply it (see lfd/memory)")
            answer = future.result()
            if answer.success or not answer.message.endswith(NOT_ENDED) or time.monotonic() > deadline:
                return answer
            time.sleep(0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self._thread.join()
        self.node.destroy_node()


class CriticNode(Node):
    def __init__(self) -> None:
        super().__init__("critic")
        max_episodes = declare(self, "max_episodes", 500, "episodes kept for critique, the most "
                               "recent ones", at_least=1)
        phases = declare(self, "decision_phases", list(DECISION_PHASES), "phases the learner "
                         "drives: their episodes are complete with all its decisions")
        depth = declare(self, "queue_depth", 5000, "depth of the odom, ball and lfd/decision "
                        "subscriptions", at_least=1)
        decision_wait = declare(self, "decision_wait", 2.0, "s after an episode's END and its last "
                                "decision that missing decisions are no longer waited for",
                                at_least=0.0, apply=self._apply_decision_wait)
        self.publish_phases = frozenset(declare(self, "publish_phases", ["critique"], "phases whose "
                                                "complete episodes are published on lfd/episode_record"))
        learner_service = declare(self, "learner_service", "/learner/apply_critique",
                                  "the learner's service that applies per-step labels")
        self.learner_timeout = declare(self, "learner_timeout", 5.0, "s to wait for the learner's "
                                       "service and its answer", above=0.0,
                                       apply=self._apply_learner_timeout)
        declare(self, "critique_log", "~/.ros/lfd/critiques.jsonl",
                "every accepted critique is appended here (JSON Lines)")
        episode_dir = declare(self, "episode_dir", "~/.ros/lfd/episodes", "the complete episodes "
                              "are kept here, for a restarted critic (empty: not kept)")

        self.store = EpisodeStore(max_episodes, phases, decision_wait)
        self.archive = None
        if episode_dir:
            self.archive = EpisodeArchive(path_parameter(self, "episode_dir"), max_episodes)
            episodes, problems = self.archive.load()
            for episode in episodes:
                self.store.restore(episode.record, episode.frame_id, episode.memory_revisions,
                                   episode.labels)
            for problem in problems:
                self.get_logger().warning(f"not restored: {problem}")
            self.get_logger().info(f"restored {len(episodes)} episodes from {self.archive.directory}")
        self.log = CritiqueLog(path_parameter(self, "critique_log"))
        self.take_period = declare(self, "take_period", 0.005, "s of wall time between takes "
                                   "of the odom, ball and lfd/decision messages waiting", above=0.0)
        self.idle_take_period = IDLE_TAKE_PERIOD  # it takes what waits before each answer anyway
        inputs = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(EpisodeEvent, "lfd/episode", self._on_episode, EVENT_QOS)
        # The per-step messages are taken in batches (module docstring), and read from their
        # bytes (lfd_learner.messages), several times faster than rclpy builds the messages.
        self.inbox = Inbox(self)
        self.inbox.subscribe(Odometry, "odom", inputs, self._on_odometry)
        self.inbox.subscribe(PoseStamped, "ball", inputs, self._on_ball)
        self.inbox.subscribe(Decision, "lfd/decision", inputs, self._on_decision)
        self.critique_publisher = self.create_publisher(CritiqueMsg, "lfd/critique", EVENT_QOS)
        self.record_publisher = self.create_publisher(EpisodeRecordMsg, "lfd/episode_record", RECORD_QOS)
        self.create_service(ListEpisodes, "~/list_episodes", self._on_list_episodes)
        self.create_service(GetEpisode, "~/get_episode", self._on_get_episode)
        self.create_service(Critique, "~/critique", self._on_critique)
        # An episode that waits for decisions that never come is complete once decision_wait
        # has passed, whether or not a message comes then (steady: sim time may stand still).
        self.create_timer(1.0, self._archive_completed, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.learner = LearnerClient(self, learner_service)
        self.get_logger().info(f"critiques go to {learner_service} and are logged to {self.log.path}")

    def _apply_decision_wait(self, seconds: float) -> None:
        self.store.decision_wait = seconds

    def _apply_learner_timeout(self, seconds: float) -> None:
        self.learner_timeout = seconds

    def destroy_node(self) -> None:
        self.learner.close()
        self.inbox.destroy()
        super().destroy_node()

    # Topics -------------------------------------------------------------------------------

    def _on_episode(self, msg: EpisodeEvent) -> None:
        info = episode_info_from_msg(msg)
        if msg.event == EpisodeEvent.START:
            self.store.start(info)
        else:
            self.store.end(info)
            self.inbox.take()  # its last steps, which came before: it is complete at once
        self._archive_completed()

    def take(self) -> bool:
        """Take the per-step messages waiting (nodes.TakesInBatches); whether there were any."""
        if not self.inbox.take():
            return False
        self._archive_completed()
        return True

    def _on_odometry(self, data: bytes, _: dict) -> None:
        self.store.add_odometry(odometry_from_data(data))

    def _on_ball(self, data: bytes, _: dict) -> None:
        self.store.add_ball(ball_from_data(data))

    def _on_decision(self, data: bytes, _: dict) -> None:
        self.store.add_decision(*decision_from_data(data))

    def _archive_completed(self) -> None:
        for episode_id in self.store.completed():
            try:
                record = self.store.record(episode_id)
            except EpisodeError as error:
                self.get_logger().error(f"episode {episode_id} neither published nor kept: {error}",
                                        throttle_duration_sec=5.0)
                continue
            if record.phase in self.publish_phases:
                store = self.store
                self.record_publisher.publish(episode_record_cdr(
                    store.info(episode_id), record, store.memory_revisions(episode_id),
                    store.frame_id(episode_id)))
            self._archive(record)

    def _archive(self, record: EpisodeRecord) -> None:
        if self.archive is None:
            return
        store, episode_id = self.store, record.episode_id
        try:
            self.archive.save(ArchivedEpisode(record, store.frame_id(episode_id),
                                              store.memory_revisions(episode_id), store.labels(episode_id)))
        except (OSError, EpisodeError) as error:
            self.get_logger().error(f"episode {episode_id} not kept in {self.archive.directory}: {error}",
                                    throttle_duration_sec=5.0)

    # Services -----------------------------------------------------------------------------

    def _on_list_episodes(self, request: ListEpisodes.Request,
                          response: ListEpisodes.Response) -> ListEpisodes.Response:
        response.episodes = [episode_event_msg(info) for info in self.store.episodes(request.max_count)]
        return response

    def _on_get_episode(self, request: GetEpisode.Request,
                        response: GetEpisode.Response) -> GetEpisode.Response:
        self.take()  # what came before the request
        episode_id = request.episode_id
        try:
            record = self.store.record(episode_id)
        except EpisodeError as error:
            response.success, response.message = False, str(error)
            return response
        store = self.store
        fill_get_episode(response, store.info(episode_id), record, store.memory_revisions(episode_id),
                         store.labels(episode_id), store.frame_id(episode_id))
        response.success, response.message = True, f"episode {episode_id}"
        gaps = record.steps - len(record.decisions)
        if record.decisions and gaps:
            response.message += f": {gaps} of its {record.steps} steps have no decision of the learner"
        return response

    def _on_critique(self, request: Critique.Request, response: Critique.Response) -> Critique.Response:
        self.take()
        episode_id = request.episode_id
        try:
            ranges = [range_from_msg(r) for r in request.ranges]
            record = self.store.record(episode_id)
            steps, labels, advice = critiqued_steps(record, ranges)
            answer = self.learner.call(ApplyCritique.Request(episode_id=episode_id, steps=steps, g=labels,
                                                             **operator_fields(advice)),
                                       self.learner_timeout)
            if not answer.success:
                raise LearnerCallError(f"the learner refused the critique: {answer.message}")
        except (EpisodeError, RangeError, LearnerCallError) as error:
            self.get_logger().warning(f"critique of episode {episode_id} refused: {error}")
            response.success, response.message = False, str(error)
            return response

        self.store.set_labels(episode_id, steps, labels)
        self._archive(record)
        response.steps_bad = sum(g < 1.0 for g in labels)
        response.steps_good = len(labels) - response.steps_bad
        response.datapoints_updated = len(answer.datapoint)
        response.memory_revision = answer.memory_revision
        response.success = True
        advised = len(answer.advised)
        response.message = (f"episode {episode_id}: {response.steps_bad} steps bad, {response.steps_good} "
                            f"good; {response.datapoints_updated} scaling factors raised"
                            + (f", {advised} datapoints advised" if advised else "")
                            + f"; memory revision {answer.memory_revision}")
        if gaps := undecided_in_ranges(record, ranges):
            shown = ", ".join(f"{t:g}" for t in gaps[:5]) + (", ..." if len(gaps) > 5 else "")
            response.message += (f"; {len(gaps)} steps in the ranges have no decision of the learner "
                                 f"(at {shown} s): not labelled")
        entry = CritiqueEntry(datetime.now(UTC).isoformat(timespec="microseconds"), episode_id,
                              request.source, tuple(ranges), tuple(steps), tuple(labels),
                              answer.memory_revision, response.datapoints_updated)
        try:
            self.log.append(entry)
        except OSError as error:
            response.message += f"; NOT LOGGED: cannot write {self.log.path}: {error}"
            self.get_logger().error(f"applied critique of episode {episode_id} not logged: {error}")
        self.critique_publisher.publish(self._critique_msg(request, entry, advice, advised))
        log_info(self, f"{request.source or 'someone'} critiqued {response.message}")
        return response

    def _critique_msg(self, request: Critique.Request, entry: CritiqueEntry,
                      advice: list[Advice | None], advised: int) -> CritiqueMsg:
        msg = CritiqueMsg(**operator_fields(advice), datapoints_advised=advised)
        msg.header.stamp = to_time(self.get_clock().now().nanoseconds)
        msg.episode_id = entry.episode_id
        msg.source = entry.source
        msg.ranges = list(request.ranges)
        msg.steps = list(entry.steps)
        msg.g = list(entry.labels)
        msg.memory_revision = entry.memory_revision
        msg.datapoints_updated = entry.datapoints_updated
        return msg


def main(args: list[str] | None = None) -> None:
    spin(CriticNode, args)


if __name__ == "__main__":
    main()

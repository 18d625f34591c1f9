"""The protocol's Graph through the ROS graph: the simulator in lockstep, the teacher, the
learner, the critic and the recorder as processes (started as `ros2 run` would), driven over
their services like a person at the command line would drive them. Unless the graph is made
with separate=True, the nodes share two processes (`composed`, composed.py): the simulator and
the learner, the lockstep chain of most steps, and the teacher, the critic and the recorder,
which read the chain's topics (the teacher drives in under a fifth of the steps). A process is
named for its nodes (its log: logs/teacher+critic+recorder.log).

An episode: /simulator/reset, wait for its END on lfd/episode; after a demonstration, wait
until the learner's lfd/memory says it holds it. The record of a critique execution is the
critic's, assembled from the topics and published on lfd/episode_record once complete; it is read
from its bytes (record_from_data), where rclpy's message classes (and /critic/get_episode's
answer) took several times as long as the critic did. A critique: /critic/critique.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from pathlib import Path

import rclpy
from lfd_critic.episode import EpisodeRecord
from lfd_critic.messages import range_msg, record_episode_id, record_from_data
from lfd_critic.ranges import CritiqueRange
from lfd_learner.nodes import EVENT_QOS, RECORD_QOS, STATUS_QOS
from lfd_learner.parameter_file import node_parameters
from lfd_sim.messages import episode_info_from_msg
from lfd_sim.world import EpisodeInfo, InitialCondition
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from lfd_experiment.graph import (
    ENDPOINTS,
    GraphError,
    NodeProcess,
    node_process,
    ros_arguments,
    wait_for_endpoints,
)
from lfd_msgs.msg import EpisodeEvent, MemoryStatus
from lfd_msgs.msg import EpisodeRecord as EpisodeRecordMsg
from lfd_msgs.srv import Approve, Critique, Reset

NODES = {"simulator": "lfd_sim", "teacher": "lfd_sim", "learner": "lfd_learner", "critic": "lfd_critic",
         "recorder": "lfd_bag"}  # each node's package
COMPOSED = (("simulator", "learner"), ("teacher", "critic", "recorder"))  # the nodes of each process
RECORDS_KEPT = 10  # the critic's latest records, of which the run asks for the last
TIMEOUT = 30.0  # s of wall time any one step of the protocol may take before the run fails


class RosGraph:
    def __init__(self, directory: Path, parameters: Path, record: bool = True,
                 separate: bool = False) -> None:
        logs = directory / "logs"
        logs.mkdir(exist_ok=True)
        # The phases whose demonstrations the learner adds to its memory (and announces on lfd/memory).
        learner = node_parameters(parameters, "learner")
        self._record_phases = list(learner["record_phases"])
        self._operator_update = learner["operator_update"]
        self._synthesising = False
        self._processes: list[NodeProcess] = []
        names = [name for name in NODES if record or name != "recorder"]
        groups = [[name] for name in names] if separate else \
            [[name for name in group if name in names] for group in COMPOSED]
        for group in groups:
            arguments = ros_arguments([parameters], {"output": str(directory / "bag")},
                                      node_name="recorder") if "recorder" in group else \
                ros_arguments([parameters])
            if len(group) == 1:
                process = node_process(NODES[group[0]], group[0], arguments=arguments, log_dir=logs)
            else:
                process = node_process("lfd_experiment", "composed", arguments=[*group, *arguments],
                                       log_dir=logs, name="+".join(group))
            self._processes.append(process)
        for process in self._processes:
            process.start()
        # Ctrl-C is the run's to handle (a KeyboardInterrupt between episodes, then close()):
        # rclpy's own handler would shut the context down under the waiting run instead.
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("experiment")
        self._ended: dict[int, EpisodeEvent] = {}
        self._memory: MemoryStatus | None = None
        self._records: dict[int, bytes] = {}  # serialized, by episode id: the latest few
        self._changed = threading.Condition()
        self.node.create_subscription(EpisodeEvent, "lfd/episode", self._on_episode, EVENT_QOS)
        self.node.create_subscription(MemoryStatus, "lfd/memory", self._on_memory, STATUS_QOS)
        self.node.create_subscription(EpisodeRecordMsg, "lfd/episode_record", self._on_record, RECORD_QOS,
                                      raw=True)
        self._reset = self.node.create_client(Reset, "/simulator/reset")
        self._critique = self.node.create_client(Critique, "/critic/critique")
        self._approve = self.node.create_client(Approve, "/learner/approve")
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        self._spinner = threading.Thread(target=self._executor.spin, daemon=True)
        self._spinner.start()
        try:
            self._wait_ready(record)
        except BaseException:
            self.close()
            raise

    def _wait_ready(self, record: bool) -> None:
        for client in (self._reset, self._critique, self._approve):
            if not client.wait_for_service(TIMEOUT):
                self._check_processes()
                raise GraphError(f"{client.srv_name} did not come up in {TIMEOUT} s")
        expected = dict(ENDPOINTS)
        expected["/lfd/memory"] = (frozenset({"learner"}), frozenset({"experiment"}))
        expected["/lfd/episode_record"] = (frozenset({"critic"}), frozenset({"experiment"}))
        if record:  # the recorder subscribes to each topic once it has a publisher
            expected = {topic: (publishers, subscribers | {"recorder"})
                        for topic, (publishers, subscribers) in expected.items()}
        try:
            wait_for_endpoints(self.node, expected, TIMEOUT)
        except GraphError:
            self._check_processes()
            raise

    def _on_episode(self, msg: EpisodeEvent) -> None:
        if msg.event == EpisodeEvent.END:
            with self._changed:
                self._ended[msg.episode_id] = msg
                self._changed.notify_all()

    def _on_memory(self, msg: MemoryStatus) -> None:
        with self._changed:
            self._memory = msg
            self._changed.notify_all()

    def _on_record(self, data: bytes) -> None:
        episode_id = record_episode_id(data)
        with self._changed:
            self._records[episode_id] = data
            for old in sorted(self._records)[:-RECORDS_KEPT]:
                del self._records[old]
            self._changed.notify_all()

    def _wait(self, condition, what: str) -> None:
        deadline = time.monotonic() + TIMEOUT
        with self._changed:
            while not condition():
                if time.monotonic() > deadline:
                    self._check_processes()
                    raise GraphError(f"timed out waiting for {what}")
                self._changed.wait(0.05)

    def _call(self, client, request):
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(TIMEOUT):
            self._check_processes()
            raise GraphError(f"{client.srv_name} did not answer in {TIMEOUT} s")
        return future.result()

    def _check_processes(self) -> None:
        for process in self._processes:
            process.check_running()

    def run_episode(self, phase: str, initial: InitialCondition) -> EpisodeInfo:
        response = self._call(self._reset, Reset.Request(phase=phase, set=initial.set, index=initial.index))
        if not response.success:
            raise GraphError(f"reset refused: {response.message}")
        episode_id = response.episode_id
        datapoints = self._memory.datapoints if self._memory is not None else 0
        self._wait(lambda: episode_id in self._ended, f"the end of episode {episode_id}")
        if self._synthesising and phase == "critique":
            self._synthesising = False
            self._wait(lambda: self._memory is not None and self._memory.datapoints > datapoints,
                       f"the learner to add the operator datapoints of episode {episode_id}")
        if phase in self._record_phases:
            self._wait(lambda: self._memory is not None and self._memory.last_trajectory == episode_id,
                       f"the learner to add demonstration {episode_id}")
        with self._changed:
            return episode_info_from_msg(self._ended.pop(episode_id))

    def record(self, info: EpisodeInfo) -> EpisodeRecord:
        episode_id = info.episode_id
        self._wait(lambda: episode_id in self._records, f"the critic's record of episode {episode_id}")
        with self._changed:
            data = self._records.pop(episode_id)
        return record_from_data(data)

    def critique(self, record: EpisodeRecord, ranges: Sequence[CritiqueRange]) -> int:
        request = Critique.Request(episode_id=record.episode_id, source="auto",
                                   ranges=[range_msg(r) for r in ranges])
        response = self._call(self._critique, request)
        if not response.success:
            raise GraphError(f"critique of episode {record.episode_id} refused: {response.message}")
        if self._operator_update == "execute" and any(r.advice is not None for r in ranges):
            self._synthesising = True  # the repeat's operator steps become datapoints at its end
        return response.datapoints_updated

    def approve(self, record: EpisodeRecord) -> int:
        response = self._call(self._approve, Approve.Request(episode_id=record.episode_id, source="auto"))
        if not response.success:
            raise GraphError(f"approval of episode {record.episode_id} refused: {response.message}")
        return response.datapoints

    def close(self) -> None:
        """Stop the nodes (the recorder last, so that it closes the bag with everything)."""
        for process in sorted(self._processes, key=lambda p: "recorder" in p.name.split("+")):
            process.stop(timeout=10.0)
        self._executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()

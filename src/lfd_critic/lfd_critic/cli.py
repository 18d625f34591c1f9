"""`teach`: a person's tools for critiquing the learner, talking to the critic node's services.

    teach episodes [-n N]                       the most recent episodes
    teach draw ID [-o FILE.png]                 draw an episode (time ticks to read ranges off)
    teach critique ID --bad 0.8:1.9 --good 0:0.8 [--label START:END:G] [--operator lead_more:2]
                                                (--operator: an advice operator on every bad range)
    teach auto ID                               the automated critic's assessment, sent as a critique
    teach approve ID                            an execution into the learner's memory
    teach demo start|stop                       mark a demonstration (any teleop on cmd_vel drives)

Times are seconds from the episode's start, ranges half-open [START, END) (lfd_critic/ranges.py).
Drawing and the automated critic take the world (bounds, interception distance, limits) from
the simulator's section of the parameter file (--parameters), the automated critic its
thresholds from the auto_critic section. Exit status: 0 done, 1 refused or no critic answering,
2 bad usage.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from lfd_learner.messages import to_ns
from lfd_learner.operators import OPERATORS, Advice, OperatorError
from lfd_learner.parameter_file import ParameterFileError, installed_config, node_parameters
from lfd_sim.world import Outcome, WorldConfig
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool

from lfd_critic.auto_critic import AutoCritic, AutoCriticConfig
from lfd_critic.errors import LfdCriticError
from lfd_critic.messages import range_msg, record_from_response
from lfd_critic.ranges import CritiqueRange
from lfd_msgs.msg import EpisodeEvent
from lfd_msgs.srv import Approve, Critique, GetEpisode, ListEpisodes

ANSWER_TIMEOUT = 30.0  # s for an answer: a critique waits for the learner (the critic's learner_timeout)


class TeachError(LfdCriticError, RuntimeError):
    """What to tell the person when a command cannot be done."""


class CriticClient:
    """Calls of the critic node's services: waiting at most timeout s for the service to appear,
    ANSWER_TIMEOUT s for its answer."""

    def __init__(self, critic: str, timeout: float, learner: str = "/learner") -> None:
        self.critic = critic.rstrip("/")
        self.learner = learner.rstrip("/")
        self.timeout = timeout
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("teach", context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def call(self, service_type: Any, name: str, request: Any, node: str = "critic") -> Any:
        """Call the critic's service name (or, node="learner", the learner's)."""
        prefix = self.critic if node == "critic" else self.learner
        service = f"{prefix}/{name}"
        client = self.node.create_client(service_type, service)
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise TeachError(f"no {node} node answers {service} (waited {self.timeout:g} s): is the "
                             f"{node} running (`ros2 run lfd_{node} {node}`), with the same "
                             "ROS_DOMAIN_ID?")
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=ANSWER_TIMEOUT)
        if not future.done():
            raise TeachError(f"{service} did not answer within {ANSWER_TIMEOUT:g} s")
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def parse_range(text: str, g: float | None = None) -> CritiqueRange:
    """START:END with the label g, or START:END:G."""
    parts = text.split(":")
    try:
        if g is None and len(parts) == 3:
            return CritiqueRange(float(parts[0]), float(parts[1]), float(parts[2]))
        if g is not None and len(parts) == 2:
            return CritiqueRange(float(parts[0]), float(parts[1]), g)
    except ValueError:
        pass
    form = "START:END:G" if g is None else "START:END"
    raise argparse.ArgumentTypeError(f"{text!r} is not {form} (seconds from the episode's start)")


def world_config(parameters: Path) -> WorldConfig:
    try:
        return WorldConfig.from_parameters(node_parameters(parameters, "simulator"))
    except (ParameterFileError, KeyError) as error:
        raise TeachError(f"{parameters}: no world parameters of the simulator ({error}); "
                         "give the parameter file with --parameters") from None


def get_episode(critic: CriticClient, episode_id: int) -> GetEpisode.Response:
    response = critic.call(GetEpisode, "get_episode", GetEpisode.Request(episode_id=episode_id))
    if not response.success:
        raise TeachError(response.message)
    return response


def send_critique(critic: CriticClient, episode_id: int, ranges: Sequence[CritiqueRange], source: str) -> str:
    request = Critique.Request(episode_id=episode_id, ranges=[range_msg(r) for r in ranges], source=source)
    response = critic.call(Critique, "critique", request)
    if not response.success:
        raise TeachError(f"critique refused: {response.message}")
    return f"applied to {response.message}"


# Commands ---------------------------------------------------------------------------------

def episodes(critic: CriticClient, args: argparse.Namespace) -> None:
    response = critic.call(ListEpisodes, "list_episodes", ListEpisodes.Request(max_count=args.n))
    if not response.episodes:
        print("no episodes yet")
        return
    print(f"{'id':>5}  {'phase':8}  {'condition':12}  {'outcome':13}  {'duration':>8}  {'steps':>5}")
    for event in response.episodes:
        initial = event.initial_condition
        condition = f"{initial.set}/{initial.index}" if initial.set else "given"
        if event.event == EpisodeEvent.START:
            outcome, duration = "running", ""
        else:
            outcome = Outcome(event.outcome).name.lower()
            duration = f"{(to_ns(event.end_stamp) - to_ns(event.start_stamp)) / 1e9:.2f} s"
        print(f"{event.episode_id:>5}  {event.phase:8}  {condition:12}  {outcome:13}  {duration:>8}  "
              f"{event.steps:>5}")


def draw(critic: CriticClient, args: argparse.Namespace) -> None:
    from lfd_critic.plot import PlotStyle, draw_episode  # matplotlib takes seconds to import: only here

    world = world_config(args.parameters)
    response = get_episode(critic, args.episode_id)
    record, labels = record_from_response(response), np.array(response.g, dtype=np.float64)
    output = args.output or Path(f"episode_{args.episode_id}.png")
    draw_episode(record, labels, world.bounds, world.success_distance, output, PlotStyle(args.tick))
    critiqued = int((~np.isnan(labels)).sum())
    print(f"episode {args.episode_id} drawn to {output} ({record.steps} steps over {record.duration:.2f} s, "
          f"{critiqued} of {len(labels)} decisions critiqued so far)")


def critique(critic: CriticClient, args: argparse.Namespace) -> None:
    ranges = [*args.bad, *args.good, *args.label]
    if not ranges:
        raise TeachError("give at least one range: --bad START:END, --good START:END or --label START:END:G")
    if args.operator is not None:
        bad = [r for r in ranges if r.g < 1.0]
        if not bad:
            raise TeachError("--operator corrects bad ranges: give at least one --bad range")
        ranges = [replace(r, advice=args.operator) if r.g < 1.0 else r for r in ranges]
    print(send_critique(critic, args.episode_id, ranges, args.source))


def approve(critic: CriticClient, args: argparse.Namespace) -> None:
    response = critic.call(Approve, "approve", Approve.Request(episode_id=args.episode_id,
                                                               source=args.source), node="learner")
    if not response.success:
        raise TeachError(f"approval refused: {response.message}")
    print(f"{response.message}; memory revision {response.memory_revision}")


def operator(text: str) -> Advice:
    try:
        return Advice.parse(text)
    except OperatorError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def auto(critic: CriticClient, args: argparse.Namespace) -> None:
    world = world_config(args.parameters)
    config = AutoCriticConfig.from_parameters(node_parameters(args.parameters, "auto_critic"))
    if config.operators:
        # Choosing an operator needs a prediction of the repeat with the learner's memory
        # (lfd_experiment/prediction.py), which this tool does not run: the rules' verdict alone.
        print(f"judging without advice operators ({', '.join(config.operators)}): teach auto "
              "does not predict repeats")
        config = replace(config, operators=())
    record = record_from_response(get_episode(critic, args.episode_id))
    assessment = AutoCritic(config, world).assess(record)
    if assessment.satisfied:
        print(f"satisfied: {assessment.reason}")
        return
    if assessment.give_up:
        print(f"gives up: {assessment.reason}")
        return
    flagged = ", ".join(f"[{r.start:g}, {r.end:g})" for r in assessment.ranges)
    print(f"flags {flagged} bad: {assessment.reason}")
    print(send_critique(critic, args.episode_id, assessment.ranges, args.source))


def demo(critic: CriticClient, args: argparse.Namespace) -> None:
    response = critic.call(SetBool, "demonstrate", SetBool.Request(data=args.action == "start"),
                           node="learner")
    if not response.success:
        raise TeachError(response.message)
    print(response.message)


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="teach", description="Critique the learner's executions through the "
                                  "critic node's services.")
    top.add_argument("--critic", default="/critic", help="the critic node (default /critic)")
    top.add_argument("--learner", default="/learner", help="the learner node (default /learner)")
    top.add_argument("--timeout", type=float, default=5.0,
                     help="s to wait for the critic's services to appear (default 5)")
    commands = top.add_subparsers(dest="command", required=True)

    command = commands.add_parser("episodes", help="list the most recent episodes")
    command.add_argument("-n", type=int, default=20, help="how many (default 20; 0: all the critic keeps)")
    command.set_defaults(run=episodes)

    def with_parameters(command: argparse.ArgumentParser) -> None:
        command.add_argument("--parameters", type=Path, default=installed_config("lfd.yaml"),
                             help="the graph's parameter file (default config/lfd.yaml)")

    command = commands.add_parser("draw", help="draw an episode to a PNG")
    command.add_argument("episode_id", type=int)
    command.add_argument("-o", "--output", type=Path, help="PNG file (default episode_ID.png)")
    command.add_argument("--tick", type=float, default=0.2, help="s between time ticks (default 0.2)")
    with_parameters(command)
    command.set_defaults(run=draw)

    command = commands.add_parser("critique", help="flag time ranges of an episode good or bad")
    command.add_argument("episode_id", type=int)
    command.add_argument("--bad", action="append", default=[], metavar="START:END",
                         type=lambda text: parse_range(text, 0.0),
                         help="a range to flag bad (g = 0); repeatable")
    command.add_argument("--good", action="append", default=[], metavar="START:END",
                         type=lambda text: parse_range(text, 1.0),
                         help="a range to flag good (g = 1); repeatable")
    command.add_argument("--label", action="append", default=[], metavar="START:END:G", type=parse_range,
                         help="a range with a graded label G in [0, 1]; repeatable")
    command.add_argument("--operator", type=operator, metavar="NAME:STRENGTH",
                         help="an advice operator on the bad ranges, e.g. lead_more:2 (operators: "
                              + ", ".join(f"{op.name} (0, {op.max_strength:g}]" for op in OPERATORS.values())
                              + ")")
    command.add_argument("--source", default="human", help="who critiques (default human)")
    command.set_defaults(run=critique)

    command = commands.add_parser("approve", help="add an execution the learner drove to its memory")
    command.add_argument("episode_id", type=int)
    command.add_argument("--source", default="human", help="who approves (default human)")
    command.set_defaults(run=approve)

    command = commands.add_parser("auto", help="let the automated critic critique an episode")
    command.add_argument("episode_id", type=int)
    command.add_argument("--source", default="auto", help="recorded as who critiqued (default auto)")
    with_parameters(command)
    command.set_defaults(run=auto)

    command = commands.add_parser("demo", help="start or stop a demonstration (the learner stops "
                                  "driving and records the commands on cmd_vel)")
    command.add_argument("action", choices=["start", "stop"])
    command.set_defaults(run=demo)
    return top


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.timeout <= 0 or not math.isfinite(args.timeout):
        print("teach: --timeout must be a positive number of seconds", file=sys.stderr)
        return 2
    critic = CriticClient(args.critic, args.timeout, args.learner)
    try:
        args.run(critic, args)
    except TeachError as error:
        print(f"teach: {error}", file=sys.stderr)
        return 1
    finally:
        critic.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

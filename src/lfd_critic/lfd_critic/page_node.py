"""The critique page: a web page for a person next to the robot, served by this node (aiohttp),
to watch the episodes, draw one, select ranges of it, critique them, and to start and stop
demonstrations and the learner.

    ros2 run lfd_critic page --ros-args --params-file config/lfd.yaml   # the address is logged

The page talks to the graph only through the critic's and the learner's ROS interfaces, so it is
no second way to change the memory: the critic's ~/list_episodes (polled every poll_period s and
pushed to the page over a websocket), ~/get_episode and ~/critique; the learner's ~/enable and
~/demonstrate, and its topics lfd/memory and lfd/demonstration. Every asset (web/: the page, its
script, d3) is served from the package's share directory; nothing is fetched from elsewhere.

HTTP interface (JSON; a refused request answers 4xx or 5xx with {"error": "..."}):
    GET  /                         the page
    GET  /api/episodes             the critic's recent episodes
    GET  /api/episodes/ID          one episode for drawing (page_api.episode_json)
    POST /api/critique             {"episode_id", "source", "ranges": [{"start", "end", "g"}]}
    POST /api/enable               {"enabled": true|false}: the learner drives or stops the robot
    POST /api/demonstration        {"start": true|false}
    GET  /ws                       a websocket: the state (episodes, who answers, memory) on change

Bad input: a malformed request is refused before the graph sees it (page_api.py); a critique
while another is being applied, or more than max_calls calls under way, is refused (429); the
critic's or learner's refusal is passed on as it is. A critic or learner that is not running
answers 503; the clients find it again when it restarts, and the page reconnects its websocket
when this node restarts.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import threading
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from aiohttp import WSMsgType, web
from ament_index_python.packages import get_package_share_directory
from lfd_learner.nodes import EVENT_QOS, STARTUP_ERRORS, STATUS_QOS, exit_with_error, init
from lfd_learner.operators import OPERATORS
from lfd_learner.parameter_file import installed_config, node_parameters
from lfd_learner.parameters import declare, path_parameter
from lfd_sim.messages import episode_info_from_msg
from lfd_sim.world import WorldConfig
from rclpy.client import Client
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import SetBool

from lfd_critic.errors import LfdCriticError
from lfd_critic.messages import range_msg, record_from_response
from lfd_critic.page_api import (
    MAX_BODY,
    PageRequestError,
    episode_id_of,
    episode_json,
    episode_summary,
    parse_critique,
    parse_switch,
)
from lfd_msgs.msg import DemonstrationEvent, MemoryStatus
from lfd_msgs.srv import Critique, GetEpisode, ListEpisodes

RETRY_PERIOD = 2.0  # s between tries of a port that is taken


class Unavailable(LfdCriticError, RuntimeError):
    """A node of the graph does not answer (503)."""


class Busy(LfdCriticError, RuntimeError):
    """Too much is under way (429)."""


class PageNode(Node):
    """The ROS side: clients of the critic and the learner, the learner's status topics."""

    def __init__(self, context: rclpy.Context) -> None:
        super().__init__("page", context=context)
        self.host = declare(self, "host", "127.0.0.1", "the address the page is served on")
        self.port = declare(self, "port", 8080, "its port", at_least=1, at_most=65535)
        critic = declare(self, "critic", "/critic", "the critic node's name").rstrip("/")
        learner = declare(self, "learner", "/learner", "the learner node's name").rstrip("/")
        self.poll_period = declare(self, "poll_period", 0.5, "s between looks at the episodes",
                                   above=0.0)
        self.call_timeout = declare(self, "call_timeout", 15.0, "s to wait for a service's answer",
                                    above=0.0)
        self.max_calls = declare(self, "max_calls", 8, "service calls under way at once", at_least=1)
        declare(self, "world_parameters", str(installed_config("lfd.yaml")),
                "the parameter file the world (bounds, limits) is read from")
        world_file = path_parameter(self, "world_parameters")
        self.world = WorldConfig.from_parameters(node_parameters(world_file, "simulator"))

        self.list_episodes = self.create_client(ListEpisodes, f"{critic}/list_episodes")
        self.get_episode = self.create_client(GetEpisode, f"{critic}/get_episode")
        self.critique = self.create_client(Critique, f"{critic}/critique")
        self.enable = self.create_client(SetBool, f"{learner}/enable")
        self.demonstrate = self.create_client(SetBool, f"{learner}/demonstrate")
        self.memory: dict[str, Any] | None = None
        self.demonstration: dict[str, Any] | None = None
        self.changed: Callable[[], object] = lambda: None  # set by the server: push the state
        self.create_subscription(MemoryStatus, "lfd/memory", self._on_memory, STATUS_QOS)
        self.create_subscription(DemonstrationEvent, "lfd/demonstration", self._on_demonstration,
                                 EVENT_QOS)

    def _on_memory(self, msg: MemoryStatus) -> None:
        self.memory = {"datapoints": msg.datapoints, "trajectories": msg.trajectories,
                       "revision": msg.revision, "file": msg.file}
        self.changed()

    def _on_demonstration(self, msg: DemonstrationEvent) -> None:
        running = msg.event == DemonstrationEvent.START
        self.demonstration = {"id": msg.demonstration_id, "running": running,
                              "datapoints": msg.datapoints, "reason": msg.reason}
        self.changed()


class PageServer:
    """The aiohttp side, in the asyncio loop of the main thread; ROS calls go through the node,
    whose executor spins in a thread of its own."""

    def __init__(self, node: PageNode) -> None:
        self.node = node
        self.loop = asyncio.get_running_loop()
        self.sockets: set[web.WebSocketResponse] = set()
        self.calls = asyncio.Semaphore(node.max_calls)
        self.critiquing = asyncio.Lock()
        self.state: dict[str, Any] = {"episodes": [], "critic": False, "learner": False,
                                      "operators": {op.name: op.max_strength for op in OPERATORS.values()}}
        node.changed = lambda: self.loop.call_soon_threadsafe(self._push)
        self.app = web.Application(client_max_size=MAX_BODY, middlewares=[self._errors])
        web_root = Path(get_package_share_directory("lfd_critic")) / "web"

        async def index(request: web.Request) -> web.StreamResponse:
            return web.FileResponse(web_root / "index.html")

        async def no_icon(request: web.Request) -> web.StreamResponse:
            return web.Response(status=204)

        self.app.add_routes([
            web.get("/", index),
            web.get("/favicon.ico", no_icon),
            web.get("/api/episodes", self._episodes),
            web.get("/api/episodes/{episode_id}", self._episode),
            web.post("/api/critique", self._critique),
            web.post("/api/enable", self._enable),
            web.post("/api/demonstration", self._demonstration),
            web.get("/ws", self._websocket),
            # follow_symlinks: a symlink install links the share directory to the sources
            web.static("/static", web_root, follow_symlinks=True),
        ])

    # ROS calls ----------------------------------------------------------------------------

    async def call(self, client: Client, request: Any) -> Any:
        """The answer of a service, awaited without blocking the loop.

        Raises:
            Unavailable: nobody serves it, or no answer within call_timeout.
            Busy: max_calls calls are under way.
        """
        if self.calls.locked():
            raise Busy(f"{self.node.max_calls} requests are under way: try again in a moment")
        async with self.calls:
            if not client.service_is_ready():
                raise Unavailable(f"nobody answers {client.srv_name}: is that node running (same "
                                  "ROS_DOMAIN_ID)? The page finds it again when it starts")
            answered = self.loop.create_future()

            def done(future: Any) -> None:
                def answer() -> None:
                    if not answered.done():
                        answered.set_result(future.result())
                self.loop.call_soon_threadsafe(answer)

            future = client.call_async(request)
            future.add_done_callback(done)
            try:
                return await asyncio.wait_for(answered, self.node.call_timeout)
            except TimeoutError:
                client.remove_pending_request(future)
                raise Unavailable(f"{client.srv_name} did not answer within "
                                  f"{self.node.call_timeout:g} s") from None

    # Handlers -----------------------------------------------------------------------------

    @web.middleware
    async def _errors(self, request: web.Request,
                      handler: Callable[[web.Request], Awaitable[web.StreamResponse]]) -> web.StreamResponse:
        """Every refusal as {"error": message} with its status."""
        try:
            return await handler(request)
        except PageRequestError as error:
            return web.json_response({"error": str(error)}, status=400)
        except Busy as error:
            return web.json_response({"error": str(error)}, status=429)
        except Unavailable as error:
            return web.json_response({"error": str(error)}, status=503)
        except web.HTTPException as error:
            if error.status < 400:
                raise
            return web.json_response({"error": error.reason}, status=error.status)

    async def _episodes(self, request: web.Request) -> web.Response:
        return web.json_response(await self._list())

    async def _list(self) -> list[dict[str, Any]]:
        response = await self.call(self.node.list_episodes, ListEpisodes.Request(max_count=0))
        return [episode_summary(episode_info_from_msg(e)) for e in reversed(response.episodes)]

    async def _episode(self, request: web.Request) -> web.Response:
        episode_id = episode_id_of(request.match_info["episode_id"])
        response = await self.call(self.node.get_episode, GetEpisode.Request(episode_id=episode_id))
        if not response.success:
            return web.json_response({"error": response.message}, status=404)
        world = self.node.world
        labels = np.array(response.g, dtype=np.float64)
        return web.json_response(episode_json(record_from_response(response), labels, world.bounds,
                                              world.success_distance))

    async def _critique(self, request: web.Request) -> web.Response:
        critique = parse_critique(await request.read())
        if self.critiquing.locked():
            raise Busy("a critique is being applied: wait for its answer")
        async with self.critiquing:
            response = await self.call(self.node.critique, Critique.Request(
                episode_id=critique.episode_id, source=critique.source,
                ranges=[range_msg(r) for r in critique.ranges]))
        if not response.success:
            return web.json_response({"error": response.message}, status=409)
        return web.json_response({"message": response.message, "steps_bad": response.steps_bad,
                                  "steps_good": response.steps_good,
                                  "datapoints_updated": response.datapoints_updated,
                                  "memory_revision": response.memory_revision})

    async def _switch(self, request: web.Request, client: Client, name: str) -> web.Response:
        value = parse_switch(await request.read(), name)
        response = await self.call(client, SetBool.Request(data=value))
        if not response.success:
            return web.json_response({"error": response.message}, status=409)
        return web.json_response({"message": response.message})

    async def _enable(self, request: web.Request) -> web.Response:
        return await self._switch(request, self.node.enable, "enabled")

    async def _demonstration(self, request: web.Request) -> web.Response:
        return await self._switch(request, self.node.demonstrate, "start")

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        socket = web.WebSocketResponse(heartbeat=10.0)
        await socket.prepare(request)
        self.sockets.add(socket)
        try:
            await socket.send_str(json.dumps(self._snapshot()))
            async for message in socket:  # the page sends nothing; this waits for the close
                if message.type == WSMsgType.ERROR:
                    break
        finally:
            self.sockets.discard(socket)
        return socket

    # State --------------------------------------------------------------------------------

    def _snapshot(self) -> dict[str, Any]:
        return {**self.state, "memory": self.node.memory, "demonstration": self.node.demonstration}

    def _push(self) -> None:
        text = json.dumps(self._snapshot())
        for socket in list(self.sockets):
            self.loop.create_task(self._send(socket, text))

    @staticmethod
    async def _send(socket: web.WebSocketResponse, text: str) -> None:
        with contextlib.suppress(ConnectionError, RuntimeError):
            await socket.send_str(text)

    async def poll(self) -> None:
        """Every poll_period: the episodes, and whether the critic and learner answer."""
        while True:
            state = dict(self.state)
            state["learner"] = self.node.enable.service_is_ready()
            try:
                state["episodes"] = await self._list()
                state["critic"] = True
            except Unavailable:
                state["critic"] = False
            except Busy:
                pass  # the person's requests come first; look again at the next poll
            if state != self.state:
                self.state = state
                self._push()
            await asyncio.sleep(self.node.poll_period)


async def serve(node: PageNode) -> None:
    server = PageServer(node)
    runner = web.AppRunner(server.app, access_log=None)
    await runner.setup()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        server.loop.add_signal_handler(sig, stop.set)
    poll = asyncio.create_task(server.poll())
    try:
        while True:  # a port still taken (an earlier page shutting down) is tried again
            try:
                await web.TCPSite(runner, node.host, node.port).start()
                break
            except OSError as error:
                node.get_logger().error(f"cannot serve http://{node.host}:{node.port}/ ({error}): "
                                        f"trying again in {RETRY_PERIOD:g} s", throttle_duration_sec=30.0)
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), RETRY_PERIOD)
                if stop.is_set():
                    return
        node.get_logger().info(f"critique page at http://{node.host}:{node.port}/")
        await stop.wait()
    finally:
        poll.cancel()
        for socket in list(server.sockets):
            await socket.close()
        await runner.cleanup()


def main(args: list[str] | None = None) -> None:
    context = rclpy.Context()
    try:
        init(args, context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = PageNode(context)
    except STARTUP_ERRORS as error:
        rclpy.try_shutdown(context=context)
        exit_with_error(error)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=lambda: _spin(executor), name="ros", daemon=True)
    thread.start()
    try:
        asyncio.run(serve(node))
    finally:
        executor.shutdown()
        thread.join(timeout=5)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _spin(executor: SingleThreadedExecutor) -> None:
    with contextlib.suppress(ExternalShutdownException):
        executor.spin()


if __name__ == "__main__":
    main()

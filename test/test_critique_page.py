"""The critique page in a real browser: headless Chromium (Debian's chromium, driven by
Playwright) against the page node and the graph (simulator in lockstep, teacher, learner,
critic) as processes. The page sees a new episode appear without reloading, a range brushed on
its time axis and sent changes the memory file, a bad range shows the refusal and changes
nothing, the stop button stops the robot, the demonstration button and key reach the learner,
bad requests get a clear message, and the page carries on when the critic and the page's own
server restart. Screenshots go to runs/test-screenshots/ for a person to look at.

Without a browser these tests skip, saying why; under CI=true a missing browser fails the run
(scripts/test.sh installs chromium where it can).
"""

from __future__ import annotations

import json
import os
import urllib.error
import urllib.request
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from geometry_msgs.msg import TwistStamped
from lfd_critic.plot import BAD
from lfd_critic.scene import colour
from lfd_experiment.graph import NodeProcess, node_process, ros_arguments, wait_for_endpoints
from lfd_learner.memory_file import load_memory
from lfd_learner.messages import command_from_twist, to_ns
from lfd_learner.nodes import EVENT_QOS, INPUT_QOS, STATUS_QOS
from rclpy.node import Node
from ros_helpers import call_service, free_port, spinning_node, wait_for
from visualization_msgs.msg import Marker, MarkerArray

from lfd_msgs.msg import EpisodeEvent, MemoryStatus
from lfd_msgs.srv import Reset

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
SCREENSHOTS = REPO / "runs" / "test-screenshots"
TIMEOUT = 60.0
UI_TIMEOUT = 30_000  # ms, for the browser's waits
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
TRAINING = 8
EXPECTED = {  # the graph's endpoints, by node name
    "/odom": ({"simulator"}, {"teacher", "learner", "critic"}),
    "/ball": ({"simulator"}, {"teacher", "learner", "critic"}),
    "/cmd_vel": ({"teacher", "learner"}, {"simulator", "learner"}),
    "/lfd/episode": ({"simulator"}, {"teacher", "learner", "critic"}),
    "/lfd/decision": ({"learner"}, {"critic"}),
    "/lfd/memory": ({"learner"}, {"page"}),
    "/lfd/scene": ({"scene"}, {"critique_page_test"}),
}


@pytest.fixture(scope="module")
def chromium() -> Iterator[Any]:
    """The browser, or a skip saying why there is none (a failure under CI=true)."""
    if not os.access(CHROMIUM, os.X_OK):
        reason = (f"no browser at {CHROMIUM}: install Debian's chromium (scripts/test.sh does, as "
                  "root) to run the critique page's browser tests")
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


@dataclass
class Graph:
    node: Node
    directory: Path
    memory_file: Path
    url: str
    processes: dict[str, NodeProcess]
    ends: dict[int, EpisodeEvent] = field(default_factory=dict)
    statuses: list[MemoryStatus] = field(default_factory=list)
    commands: list[tuple[int, Any]] = field(default_factory=list)  # (stamp, command) on cmd_vel
    scenes: list[MarkerArray] = field(default_factory=list)
    next_condition: int = 0

    def start(self, package: str, executable: str, **parameters: object) -> None:
        arguments = ros_arguments([PARAMETERS], parameters, node_name=executable)
        self.processes[executable] = node_process(package, executable, arguments=arguments,
                                                  log_dir=self.directory).start()

    def start_page(self) -> None:
        port = int(self.url.rsplit(":", 1)[1].strip("/"))
        self.start("lfd_critic", "page", port=port, world_parameters=str(PARAMETERS))
        assert wait_for(lambda: self._answers("/api/episodes"), TIMEOUT), "the page does not answer"

    def start_critic(self) -> None:
        self.start("lfd_critic", "critic", critique_log=str(self.directory / "critiques.jsonl"),
                   episode_dir=str(self.directory / "episodes"), use_sim_time=True,
                   learner_timeout=TIMEOUT)

    def _answers(self, path: str) -> bool:
        try:
            with urllib.request.urlopen(self.url + path, timeout=5):
                return True
        except (urllib.error.URLError, ConnectionError):
            return False

    def run(self, phase: str, set_name: str, index: int) -> EpisodeEvent:
        response = call_service(self.node.create_client(Reset, "/simulator/reset"),
                                Reset.Request(phase=phase, set=set_name, index=index), TIMEOUT)
        assert response.success, response.message
        end = wait_for(lambda: self.ends.get(response.episode_id), TIMEOUT)
        assert end is not None, f"episode {response.episode_id} did not end"
        return end

    def critique_episode(self, min_steps: int = 30, complete: bool = True) -> EpisodeEvent:
        """A critique episode of at least min_steps, once the critic has all of it (if complete:
        a disabled learner takes no decisions, and the critic never has all of such an episode)."""
        for _ in range(30):
            end = self.run("critique", "critiq", self.next_condition)
            self.next_condition += 1
            if end.steps >= min_steps and not complete:
                return end
            if end.steps >= min_steps:
                path = f"/api/episodes/{end.episode_id}"
                assert wait_for(lambda path=path: self.request("GET", path)[0] == 200, TIMEOUT), \
                    f"the critic has not all of episode {end.episode_id}"
                return end
        raise AssertionError(f"no critique episode of {min_steps} steps")

    def commands_of(self, end: EpisodeEvent) -> list[Any]:
        """The commands sent in an episode, one per step."""
        start, stop = to_ns(end.start_stamp), to_ns(end.end_stamp)
        return [command for stamp, command in list(self.commands) if start <= stamp < stop]

    def request(self, method: str, path: str, body: bytes | None = None) -> tuple[int, dict]:
        """An HTTP request to the page's server: status and JSON answer."""
        request = urllib.request.Request(self.url + path, data=body, method=method,
                                         headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(request, timeout=TIMEOUT) as response:
                return response.status, json.loads(response.read())
        except urllib.error.HTTPError as error:
            return error.code, json.loads(error.read())


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Graph]:
    directory = tmp_path_factory.mktemp("critique_page")
    lockstep = {"stamped_cmd": True, "use_sim_time": True}
    with spinning_node("critique_page_test") as node:
        graph = Graph(node, directory, directory / "memory.npz", f"http://127.0.0.1:{free_port()}", {})
        try:
            graph.start("lfd_sim", "simulator", clock_mode="lockstep", stamped_cmd=True,
                        initial_conditions=str(REPO / "config" / "initial_conditions.csv"))
            graph.start("lfd_sim", "teacher", **lockstep)
            graph.start("lfd_learner", "learner", memory_file=str(graph.memory_file), **lockstep)
            graph.start_critic()
            graph.start_page()
            graph.start("lfd_critic", "scene", world_parameters=str(PARAMETERS), use_sim_time=True)
            node.create_subscription(EpisodeEvent, "lfd/episode", lambda m: m.event == EpisodeEvent.END
                                     and graph.ends.setdefault(m.episode_id, m), EVENT_QOS)
            node.create_subscription(MemoryStatus, "lfd/memory", graph.statuses.append, STATUS_QOS)
            node.create_subscription(MarkerArray, "lfd/scene", graph.scenes.append, 10)
            node.create_subscription(TwistStamped, "cmd_vel", lambda m: graph.commands.append(
                (to_ns(m.header.stamp), command_from_twist(m))), INPUT_QOS)
            wait_for_endpoints(node, EXPECTED, TIMEOUT)
            for index in range(TRAINING):
                graph.run("train", "train", index)
                assert wait_for(lambda index=index: graph.statuses
                                and graph.statuses[-1].trajectories == index + 1, TIMEOUT)
            yield graph
        finally:
            for process in reversed(graph.processes.values()):
                process.stop()


@pytest.fixture
def page(chromium: Any, graph: Graph) -> Iterator[Any]:
    context = chromium.new_context(viewport={"width": 1300, "height": 900})
    page = context.new_page()
    page.set_default_timeout(UI_TIMEOUT)
    page.goto(graph.url + "/")
    page.wait_for_selector("#critic-status.up")
    page.wait_for_selector("#learner-status.up")
    yield page
    context.close()


def screenshot(page: Any, name: str) -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    path = SCREENSHOTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    print(f"screenshot: {path}")
    return path


def brush(page: Any, selector: str, x0: float, y0: float, x1: float, y1: float) -> None:
    """Drag over an element from (x0, y0) to (x1, y1), in its own pixels."""
    box = page.locator(selector).bounding_box()
    page.mouse.move(box["x"] + x0, box["y"] + y0)
    page.mouse.down()
    page.mouse.move(box["x"] + (x0 + x1) / 2, box["y"] + (y0 + y1) / 2, steps=5)
    page.mouse.move(box["x"] + x1, box["y"] + y1, steps=5)
    page.mouse.up()


def test_a_new_episode_appears_live_and_a_brushed_range_changes_the_memory(page: Any, graph: Graph) -> None:
    end = graph.critique_episode()
    row = page.locator(f"#episodes tr[data-id='{end.episode_id}']")
    row.locator("td.timeout, td.success, td.out_of_bounds").wait_for()  # live, no reload
    row.click()
    page.wait_for_function(f"document.querySelectorAll('#map .robot-path line').length === {end.steps}")
    duration = (to_ns(end.end_stamp) - to_ns(end.start_stamp)) / 1e9

    # The time axis: 30 px margins on a 640 px wide svg.
    def x(t: float) -> float:
        return 30 + t / duration * 580

    brush(page, "#timeline", x(0.2), 20, x(0.8), 20)
    page.wait_for_function("document.getElementById('selection-text').textContent.startsWith('[')")
    page.click("#add-bad")
    start = float(page.locator("#ranges tbody tr .start").input_value())
    stop = float(page.locator("#ranges tbody tr .end").input_value())
    assert abs(start - 0.2) < 0.03 and abs(stop - 0.8) < 0.03, (start, stop)
    # Brushing the path selects the steps drawn inside the rectangle.
    brush(page, "#map", 40, 40, 620, 420)
    page.wait_for_function("document.getElementById('selection-text').textContent.startsWith('[0.00,')")
    page.locator("#slider").fill("0.4")  # the replay moves the markers
    page.locator("#slider").dispatch_event("input")
    assert page.locator("#slider-time").text_content() == "0.40 s"

    before = graph.memory_file.read_bytes()
    revision = load_memory(graph.memory_file).revision
    page.click("#send")
    page.wait_for_selector("#answer.ok")
    answer = page.locator("#answer").text_content()
    assert answer.startswith(f"applied: episode {end.episode_id}: ") and "steps bad" in answer, answer
    assert wait_for(lambda: graph.memory_file.read_bytes() != before, TIMEOUT)
    assert load_memory(graph.memory_file).revision == revision + 1
    page.wait_for_selector("#map .robot-path line[data-label='bad']", state="attached")  # redrawn
    screenshot(page, "critique_page")

    # The scene node draws the critiqued path, red where bad, for Foxglove and RViz.
    red = colour(BAD)

    def critiqued() -> list:
        return [m for array in list(graph.scenes) for m in array.markers if m.ns == "critique"
                and any((c.r, c.g, c.b, c.a) == red for c in m.colors)]

    markers = wait_for(critiqued, TIMEOUT)
    assert markers and markers[-1].type == Marker.LINE_LIST and len(markers[-1].points) == 2 * end.steps
    namespaces = {m.ns for m in graph.scenes[-1].markers}
    assert {"bounds", "robot_trail", "ball_trail", "interception", "critique"} <= namespaces


def test_a_bad_range_shows_the_refusal_and_changes_nothing(page: Any, graph: Graph) -> None:
    end = graph.critique_episode()
    page.locator(f"#episodes tr[data-id='{end.episode_id}'] td.timeout, "
                 f"#episodes tr[data-id='{end.episode_id}'] td.success, "
                 f"#episodes tr[data-id='{end.episode_id}'] td.out_of_bounds").click()
    page.wait_for_selector("#map .robot-path line", state="attached")
    before = graph.memory_file.read_bytes()
    for start, stop, grade, message in (
            ("0.9", "0.3", None, "start must be before end"),
            ("0.0", "99", None, "is outside the episode"),
            ("0.0", "0.4", "abc", 'range 1: g must be a number, got "abc"')):
        page.click("#add-range")
        row = page.locator("#ranges tbody tr").last
        row.locator(".start").fill(start)
        row.locator(".end").fill(stop)
        if grade is not None:
            row.locator(".label").select_option("grade")
            row.locator(".g").fill(grade)
        page.click("#send")
        page.wait_for_selector("#answer.error")
        assert message in page.locator("#answer").text_content()
        assert graph.memory_file.read_bytes() == before
        row.locator(".remove").click()
        page.evaluate("document.getElementById('answer').className = ''")
    screenshot(page, "critique_page_refusal")


def test_the_stop_button_stops_the_robot(page: Any, graph: Graph) -> None:
    page.click("#robot-stop")
    page.wait_for_function("document.getElementById('notice').textContent.includes('disabled')")
    end = graph.critique_episode(min_steps=1, complete=False)
    sent = wait_for(lambda: graph.commands_of(end) if len(graph.commands_of(end)) == end.steps else None,
                    TIMEOUT)
    assert sent and all(c.v == 0.0 and c.omega == 0.0 for c in sent)
    page.keyboard.press("Escape")
    page.click("#robot-resume")
    page.wait_for_function("document.getElementById('notice').textContent === 'enabled'")
    end = graph.critique_episode(min_steps=1)
    assert wait_for(lambda: any(c.v != 0.0 or c.omega != 0.0 for c in graph.commands_of(end)), TIMEOUT)
    # The space key stops it too.
    page.locator("body").press(" ")
    page.wait_for_function("document.getElementById('notice').textContent.includes('disabled')")
    page.click("#robot-resume")
    page.wait_for_function("document.getElementById('notice').textContent === 'enabled'")


def test_the_demonstration_button_and_key_reach_the_learner(page: Any, graph: Graph) -> None:
    page.click("#demo-start")
    page.wait_for_function("/demonstration \\d+ starts with the next episode/"
                           ".test(document.getElementById('notice').textContent)")
    page.click("#demo-start")  # once more: the learner refuses, and says why
    page.wait_for_function("document.getElementById('notice').textContent.includes('already running')")
    page.locator("body").press("d")  # the key stops what runs
    page.wait_for_function("/demonstration \\d+ stopped/.test(document.getElementById('notice').textContent)")
    page.locator("body").press("d")
    page.wait_for_function("/starts with the next/.test(document.getElementById('notice').textContent)")
    page.click("#demo-stop")
    page.wait_for_function("/demonstration \\d+ stopped/.test(document.getElementById('notice').textContent)")


def test_bad_requests_get_a_clear_message_and_change_nothing(graph: Graph) -> None:
    end = graph.critique_episode()
    before = graph.memory_file.read_bytes()

    def critique(body: Any) -> tuple[int, dict]:
        return graph.request("POST", "/api/critique", json.dumps(body).encode())

    good = {"episode_id": end.episode_id, "ranges": [{"start": 0.0, "end": 0.4, "g": 0}]}
    refusals = [
        (graph.request("POST", "/api/critique", b"{not json"), 400, "the request is not JSON"),
        (critique({"ranges": good["ranges"]}), 400, "episode_id must be a whole number >= 1, got null"),
        (critique({**good, "ranges": [{"start": "a", "end": 0.4, "g": 0}]}), 400,
         'range 1: start must be a number, got "a"'),
        (critique({**good, "ranges": [{"start": 0, "end": 0.4, "g": "bad"}]}), 400,
         'range 1: g must be a number, got "bad"'),
        (critique({**good, "ranges": [{"start": 0, "end": 0.4}]}), 400, "range 1 has no g"),
        (critique({**good, "ranges": []}), 400, "ranges must be a list of 1 to 100 ranges"),
        (critique({**good, "episode_id": 999}), 409, "episode 999 is not known to the critic"),
        (graph.request("GET", "/api/episodes/999"), 404, "episode 999 is not known to the critic"),
        (graph.request("GET", "/api/episodes/x"), 400, 'episode_id must be a whole number >= 1, got "x"'),
        (graph.request("POST", "/api/enable", b'{"enabled": "yes"}'), 400, 'enabled must be true or false'),
        (graph.request("POST", "/api/critique", b"[" * 70000), 413, "Request Entity Too Large"),
    ]
    for (status, answer), expected_status, message in refusals:
        assert status == expected_status and message in answer["error"], (status, answer)
    assert graph.memory_file.read_bytes() == before

    # A flood: 24 critiques at once. One is applied at a time; the others are refused, saying so.
    revision = load_memory(graph.memory_file).revision
    with ThreadPoolExecutor(24) as pool:
        answers = list(pool.map(lambda _: critique(good), range(24)))
    applied = [a for status, a in answers if status == 200]
    busy = [a for status, a in answers if status == 429]
    assert len(applied) + len(busy) == 24 and applied and busy, [a for s, a in answers if s not in (200, 429)]
    assert all("is being applied" in a["error"] or "requests are under way" in a["error"] for a in busy)
    assert load_memory(graph.memory_file).revision == revision + len(applied)


def test_the_page_carries_on_when_the_critic_and_its_server_restart(page: Any, graph: Graph) -> None:
    graph.processes["critic"].stop()
    page.wait_for_selector("#critic-status.down")
    graph.start_critic()
    page.wait_for_selector("#critic-status.up")
    end = graph.critique_episode(min_steps=1, complete=False)  # the new critic's episodes appear
    page.locator(f"#episodes tr[data-id='{end.episode_id}']").wait_for()

    graph.processes["page"].stop()
    page.wait_for_selector("#page-status.down")
    graph.start_page()
    page.wait_for_selector("#page-status.up")  # the websocket reconnected, no reload
    end = graph.critique_episode(min_steps=1, complete=False)
    page.locator(f"#episodes tr[data-id='{end.episode_id}']").wait_for()

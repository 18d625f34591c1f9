// The critique page: episodes live over a websocket, one episode drawn with d3 (to scale, as in
// the paper's Fig. 6), ranges selected by brushing, sent to the critic through this page's server.
"use strict";

const COLOURS = { none: "#1f77b4", good: "#2ca02c", bad: "#d62728", ball: "#ff7f0e",
                  circle: "#9467bd", bounds: "#000" };
const TICK = 0.2; // s between labelled time ticks
// The fields of one range, read from its row and sent as they are (the server checks them).
const RANGE_FIELDS = [
  { name: "start", read: (row) => numberOrText(row.querySelector(".start").value) },
  { name: "end", read: (row) => numberOrText(row.querySelector(".end").value) },
  { name: "g", read: (row) => numberOrText(row.querySelector(".g").value) },
  { name: "operator", read: (row) => row.querySelector(".operator").value },
  { name: "strength", read: (row) => numberOrText(row.querySelector(".strength").value) },
];

const state = { episodes: [], episode: null, selection: null, demonstrating: false, socket: null,
                operators: {} };
const $ = (id) => document.getElementById(id);

function numberOrText(text) {
  const value = Number(text);
  return text.trim() !== "" && Number.isFinite(value) ? value : text;
}

function notice(text, error = false) {
  $("notice").textContent = text;
  $("notice").className = error ? "error" : "";
}

async function api(method, path, body) {
  const options = { method, headers: { "Content-Type": "application/json" } };
  if (body !== undefined) options.body = JSON.stringify(body);
  let response;
  try {
    response = await fetch(path, options);
  } catch (error) {
    throw new Error(`the page's server does not answer (${error.message})`);
  }
  const answer = await response.json().catch(() => ({ error: `${response.status} ${response.statusText}` }));
  if (!response.ok) throw new Error(answer.error || `${response.status}`);
  return answer;
}

// Live state -------------------------------------------------------------------------------

function connect() {
  const socket = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  state.socket = socket;
  socket.onopen = () => badge("page-status", true);
  socket.onmessage = (event) => update(JSON.parse(event.data));
  socket.onclose = () => {
    badge("page-status", false);
    setTimeout(connect, 1000); // the server restarted or the network dropped: try again
  };
}

function badge(id, up) {
  $(id).className = `badge ${up ? "up" : "down"}`;
}

function update(live) {
  badge("critic-status", live.critic);
  badge("learner-status", live.learner);
  const memory = live.memory;
  $("memory").textContent = memory
    ? `memory: ${memory.datapoints} datapoints, ${memory.trajectories} demonstrations, revision ${memory.revision}`
    : "memory: not heard from the learner";
  const demonstration = live.demonstration;
  if (demonstration && JSON.stringify(demonstration) !== state.lastMark) {
    state.lastMark = JSON.stringify(demonstration);
    state.demonstrating = demonstration.running; // a STOP may come from an episode's end
  }
  $("demo-state").textContent = !demonstration ? ""
    : demonstration.running ? `demonstration ${demonstration.id} running`
    : `demonstration ${demonstration.id}: ${demonstration.datapoints} datapoints (${demonstration.reason})`;
  const selected = state.episode && live.episodes.find((e) => e.id === state.episode.id);
  if (selected && state.episode.outcome === "running" && selected.outcome !== "running") {
    select(selected.id); // it ended: draw it whole
  }
  state.episodes = live.episodes;
  state.operators = live.operators || {};
  renderEpisodes();
}

function renderEpisodes() {
  const rows = d3.select("#episodes tbody").selectAll("tr").data(state.episodes, (e) => e.id);
  rows.exit().remove();
  const added = rows.enter().append("tr").on("click", (event, e) => select(e.id));
  added.merge(rows)
    .attr("data-id", (e) => e.id)
    .classed("selected", (e) => state.episode && state.episode.id === e.id)
    .html((e) => `<td>${e.id}</td><td>${e.phase}</td><td>${e.condition}</td>` +
      `<td class="${e.outcome}">${e.outcome.replace(/_/g, " ")}</td>` +
      `<td>${e.duration === null ? "" : e.duration.toFixed(2)}</td>`)
    .order();
}

async function select(id) {
  try {
    const episode = await api("GET", `/api/episodes/${id}`);
    state.episode = episode;
    state.selection = null;
    draw(episode);
    renderEpisodes();
    showSelection();
  } catch (error) {
    notice(`episode ${id}: ${error.message}`, true);
  }
}

// Drawing ----------------------------------------------------------------------------------

function labelColour(g) {
  return g === null || g === undefined ? COLOURS.none : g >= 1 ? COLOURS.good : COLOURS.bad;
}

function draw(episode) {
  $("episode-title").textContent =
    `episode ${episode.id} (${episode.phase}, ${episode.condition}): ${episode.outcome.replace(/_/g, " ")}` +
    (episode.duration === null ? "" : ` after ${episode.duration.toFixed(2)} s`);
  drawMap(episode);
  drawTimeline(episode);
  const slider = $("slider");
  slider.max = episode.duration;
  slider.value = episode.duration;
  replayAt(episode.duration);
}

function stepLabels(episode) {
  // The label of each motion segment k (state k to k + 1): its decision's, by time.
  const byTime = new Map(episode.decision_times.map((t, i) => [t.toFixed(4), episode.labels[i]]));
  return episode.times.slice(0, -1).map((t) => byTime.get(t.toFixed(4)) ?? null);
}

function drawMap(episode) {
  const svg = d3.select("#map");
  svg.selectAll("*").remove();
  const width = +svg.attr("width"), height = +svg.attr("height"), margin = 30;
  const points = [...episode.robot.map((p) => [p[0], p[1]]), ...episode.ball];
  const meet = episode.ball[episode.ball.length - 1];
  const r = episode.success_distance;
  points.push([meet[0] - r, meet[1] - r], [meet[0] + r, meet[1] + r]);
  const b = episode.bounds;
  const pad = 0.4;
  let x0 = Math.max(d3.min(points, (p) => p[0]) - pad, b.x_min - 0.15);
  let x1 = Math.min(d3.max(points, (p) => p[0]) + pad, b.x_max + 0.15);
  let y0 = Math.max(d3.min(points, (p) => p[1]) - pad, b.y_min - 0.15);
  let y1 = Math.min(d3.max(points, (p) => p[1]) + pad, b.y_max + 0.15);
  // Equal scales (to scale): widen the narrower span.
  const scale = Math.min((width - 2 * margin) / (x1 - x0), (height - 2 * margin) / (y1 - y0));
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  x0 = cx - (width - 2 * margin) / scale / 2; x1 = cx + (width - 2 * margin) / scale / 2;
  y0 = cy - (height - 2 * margin) / scale / 2; y1 = cy + (height - 2 * margin) / scale / 2;
  const x = d3.scaleLinear([x0, x1], [margin, width - margin]);
  const y = d3.scaleLinear([y0, y1], [height - margin, margin]);
  state.map = { x, y };

  const defs = svg.append("defs");
  for (const [name, colour] of Object.entries(COLOURS)) {
    defs.append("marker").attr("id", `arrow-${name}`).attr("viewBox", "0 0 10 10")
      .attr("markerUnits", "userSpaceOnUse").attr("refX", 8).attr("refY", 5)
      .attr("markerWidth", 11).attr("markerHeight", 11)
      .attr("orient", "auto").append("path").attr("d", "M0,0L10,5L0,10z").attr("fill", colour);
  }
  svg.append("g").attr("class", "axis").attr("transform", `translate(0,${height - margin})`)
    .call(d3.axisBottom(x).ticks(8));
  svg.append("g").attr("class", "axis").attr("transform", `translate(${margin},0)`)
    .call(d3.axisLeft(y).ticks(6));
  svg.append("rect").attr("class", "bounds")
    .attr("x", x(b.x_min)).attr("y", y(b.y_max))
    .attr("width", x(b.x_max) - x(b.x_min)).attr("height", y(b.y_min) - y(b.y_max))
    .attr("fill", "none").attr("stroke", COLOURS.bounds).attr("stroke-width", 1.5);
  svg.append("circle").attr("class", "interception")
    .attr("cx", x(meet[0])).attr("cy", y(meet[1])).attr("r", r * scale)
    .attr("fill", "none").attr("stroke", COLOURS.circle).attr("stroke-dasharray", "5,3");

  const ball = episode.ball;
  svg.append("path").attr("class", "ball-path").attr("d", d3.line().x((p) => x(p[0])).y((p) => y(p[1]))(ball))
    .attr("fill", "none").attr("stroke", COLOURS.ball).attr("stroke-width", 2);
  const labels = stepLabels(episode);
  const robot = episode.robot;
  const every = Math.max(1, Math.floor(robot.length / 8));
  svg.append("g").attr("class", "robot-path").selectAll("line").data(labels).join("line")
    .attr("x1", (g, k) => x(robot[k][0])).attr("y1", (g, k) => y(robot[k][1]))
    .attr("x2", (g, k) => x(robot[k + 1][0])).attr("y2", (g, k) => y(robot[k + 1][1]))
    .attr("stroke", labelColour).attr("stroke-width", 3)
    .attr("data-label", (g) => (g === null ? "none" : g >= 1 ? "good" : "bad"))
    .attr("marker-end", (g, k) => (k % every === every - 1 || k === labels.length - 1
      ? `url(#arrow-${g === null ? "none" : g >= 1 ? "good" : "bad"})` : null));
  const ballEvery = Math.max(1, Math.floor(ball.length / 6));
  const ballArrows = d3.range(ball.length - 1)
    .filter((k) => k % ballEvery === ballEvery - 1 || k === ball.length - 2);
  svg.append("g").selectAll("line").data(ballArrows).join("line")
    .attr("x1", (k) => x(ball[k][0])).attr("y1", (k) => y(ball[k][1]))
    .attr("x2", (k) => x(ball[k + 1][0])).attr("y2", (k) => y(ball[k + 1][1]))
    .attr("stroke", COLOURS.ball).attr("marker-end", "url(#arrow-ball)");

  // Time ticks: the state nearest each multiple of TICK, labelled with its time.
  const ticks = d3.range(0, episode.duration + 1e-9, TICK).map((t) => {
    const k = d3.leastIndex(episode.times, (a, b2) => Math.abs(a - t) - Math.abs(b2 - t));
    return { t, k };
  });
  const tickGroup = svg.append("g").attr("class", "ticks");
  tickGroup.selectAll("circle").data(ticks).join("circle")
    .attr("cx", (d) => x(robot[d.k][0])).attr("cy", (d) => y(robot[d.k][1])).attr("r", 3)
    .attr("fill", "white").attr("stroke", "black");
  let last = null; // a label only where it does not overlap the one before
  const labelled = ticks.filter((d) => {
    const p = [x(robot[d.k][0]), y(robot[d.k][1])];
    if (last && Math.hypot(p[0] - last[0], p[1] - last[1]) < 16) return false;
    last = p;
    return true;
  });
  tickGroup.selectAll("text").data(labelled).join("text").attr("x", (d) => x(robot[d.k][0]) + 4).attr("y", (d) => y(robot[d.k][1]) - 4)
    .attr("font-size", 9).text((d) => d.t.toFixed(1));

  svg.append("circle").attr("id", "robot-now").attr("r", 6).attr("fill", "#1f77b4").attr("opacity", 0.6);
  svg.append("circle").attr("id", "ball-now").attr("r", 5).attr("fill", COLOURS.ball).attr("opacity", 0.6);

  // Brushing the path: the steps whose robot position is inside the rectangle.
  const brush = d3.brush().extent([[margin, margin], [width - margin, height - margin]])
    .on("end", (event) => {
      if (!event.selection) return;
      const [[px0, py0], [px1, py1]] = event.selection;
      const inside = episode.decision_times.filter((t, i) => {
        const k = episode.times.findIndex((s) => Math.abs(s - t) < 1e-6);
        const p = robot[k];
        return p && x(p[0]) >= px0 && x(p[0]) <= px1 && y(p[1]) >= py0 && y(p[1]) <= py1;
      });
      if (inside.length) setSelection(d3.min(inside), nextTime(episode, d3.max(inside)));
      else notice("no step of the robot's path in that rectangle", true);
    });
  svg.append("g").attr("class", "map-brush").call(brush);
}

function nextTime(episode, t) {
  // The end of the step at t: the next state's time (ranges are [start, end)).
  const later = episode.times.find((s) => s > t + 1e-6);
  return later === undefined ? episode.duration : later;
}

function drawTimeline(episode) {
  const svg = d3.select("#timeline");
  svg.selectAll("*").remove();
  const width = +svg.attr("width"), margin = 30;
  const x = d3.scaleLinear([0, Math.max(episode.duration, 0.04)], [margin, width - margin]);
  state.timeline = x;
  const labels = episode.labels;
  svg.append("g").selectAll("rect").data(episode.decision_times).join("rect")
    .attr("x", (t) => x(t)).attr("y", 10).attr("height", 22)
    .attr("width", (t) => Math.max(1, x(nextTime(episode, t)) - x(t)))
    .attr("fill", (t, i) => labelColour(labels[i])).attr("opacity", 0.7);
  svg.append("g").attr("class", "axis").attr("transform", "translate(0,36)")
    .call(d3.axisBottom(x).ticks(Math.min(30, Math.ceil(episode.duration / TICK))).tickFormat(d3.format(".1f")));
  const brush = d3.brushX().extent([[margin, 5], [width - margin, 36]])
    .on("end", (event) => {
      if (!event.selection) return;
      const [t0, t1] = event.selection.map(x.invert);
      setSelection(Math.max(0, t0), Math.min(episode.duration, t1));
    });
  svg.append("g").attr("class", "time-brush").call(brush);
}

function setSelection(start, end) {
  state.selection = [Math.round(start * 100) / 100, Math.round(end * 100) / 100];
  showSelection();
}

function showSelection() {
  const s = state.selection;
  $("selection-text").textContent = s ? `[${s[0].toFixed(2)}, ${s[1].toFixed(2)}) s` : "nothing";
  $("add-bad").disabled = $("add-good").disabled = !s;
}

// Replay -----------------------------------------------------------------------------------

let playing = null;

function replayAt(t) {
  const episode = state.episode;
  if (!episode) return;
  const k = d3.bisectLeft(episode.times, t - 1e-9);
  const i = Math.min(k, episode.times.length - 1);
  const { x, y } = state.map;
  d3.select("#robot-now").attr("cx", x(episode.robot[i][0])).attr("cy", y(episode.robot[i][1]));
  d3.select("#ball-now").attr("cx", x(episode.ball[i][0])).attr("cy", y(episode.ball[i][1]));
  d3.selectAll("#map .robot-path line").attr("opacity", (g, j) => (j < i ? 1 : 0.15));
  $("slider-time").textContent = `${(+t).toFixed(2)} s`;
}

function play() {
  const episode = state.episode;
  if (!episode) return;
  if (playing) {
    playing.stop();
    playing = null;
    $("play").textContent = "Play";
    return;
  }
  $("play").textContent = "Pause";
  const from = +$("slider").value >= episode.duration ? 0 : +$("slider").value;
  playing = d3.timer((elapsed) => {
    const t = Math.min(episode.duration, from + elapsed / 1000);
    $("slider").value = t;
    replayAt(t);
    if (t >= episode.duration) play();
  });
}

// Ranges and critique ----------------------------------------------------------------------

function addRange(start = "", end = "", label = "bad") {
  const row = document.createElement("tr");
  row.innerHTML = `<td><input class="start" value="${start}"></td><td><input class="end" value="${end}"></td>` +
    `<td><select class="label"><option value="bad">bad</option><option value="good">good</option>` +
    `<option value="grade">grade</option></select></td>` +
    `<td><input class="g"></td><td><select class="operator"><option value="">none</option>` +
    Object.entries(state.operators).map(([name, max]) =>
      `<option value="${name}" title="strength in (0, ${max}]">${name}</option>`).join("") +
    `</select></td><td><input class="strength" size="4"></td>` +
    `<td><button class="remove">remove</button></td>`;
  const select = row.querySelector(".label"), g = row.querySelector(".g");
  select.value = label;
  const sync = () => {
    if (select.value !== "grade") g.value = select.value === "good" ? "1" : "0";
    g.disabled = select.value !== "grade";
  };
  select.addEventListener("change", sync);
  sync();
  row.querySelector(".remove").addEventListener("click", () => { row.remove(); refreshSend(); });
  $("ranges").querySelector("tbody").appendChild(row);
  refreshSend();
}

function refreshSend() {
  $("send").disabled = !state.episode || !$("ranges").querySelector("tbody tr");
}

async function send() {
  const rows = [...$("ranges").querySelectorAll("tbody tr")];
  const ranges = rows.map((row) => Object.fromEntries(RANGE_FIELDS.map((f) => [f.name, f.read(row)])));
  const answer = $("answer");
  answer.textContent = "sending...";
  answer.className = "";
  try {
    const result = await api("POST", "/api/critique", { episode_id: state.episode.id, source: "human", ranges });
    answer.textContent = `applied: ${result.message}`;
    answer.className = "ok";
    rows.forEach((row) => row.remove());
    refreshSend();
    select(state.episode.id); // redraw with the new labels
  } catch (error) {
    answer.textContent = `refused: ${error.message}`;
    answer.className = "error";
  }
}

// Demonstrations and the robot -------------------------------------------------------------

async function post(path, body) {
  try {
    const result = await api("POST", path, body);
    notice(result.message);
  } catch (error) {
    notice(error.message, true);
  }
}

async function demonstrate(start) {
  // Known at once from the answer: the START mark comes only with the demonstration's first step.
  try {
    const result = await api("POST", "/api/demonstration", { start });
    state.demonstrating = start;
    notice(result.message);
  } catch (error) {
    notice(error.message, true);
  }
}

function stopRobot() {
  return post("/api/enable", { enabled: false });
}

document.addEventListener("keydown", (event) => {
  if (["INPUT", "SELECT", "TEXTAREA"].includes(event.target.tagName)) return;
  if (event.key === "d") demonstrate(!state.demonstrating);
  else if (event.key === " ") {
    event.preventDefault();
    stopRobot();
  }
});

$("demo-start").addEventListener("click", () => demonstrate(true));
$("demo-stop").addEventListener("click", () => demonstrate(false));
$("robot-stop").addEventListener("click", stopRobot);
$("robot-resume").addEventListener("click", () => post("/api/enable", { enabled: true }));
$("play").addEventListener("click", play);
$("slider").addEventListener("input", (event) => replayAt(+event.target.value));
$("add-bad").addEventListener("click", () => addRange(state.selection[0], state.selection[1], "bad"));
$("add-good").addEventListener("click", () => addRange(state.selection[0], state.selection[1], "good"));
$("add-range").addEventListener("click", () => addRange());
$("send").addEventListener("click", send);
connect();

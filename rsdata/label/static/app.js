// rsdata label: the workbench page. Plain JS, no libraries, no network but this server.
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token") || "";
const $ = (sel) => document.querySelector(sel);
const state = {
  episodes: [], sortKey: "id", sortDir: 1,
  ep: null,            // the loaded episode view (numbers, times_ms, gaps, revision, …)
  segments: [],        // the draft: {type, start, end, text, provenance}
  proposals: [],       // proposed segments (provenance "predicted"), not in the draft until accepted
  selected: null,      // {kind: "draft"|"proposal", index}
  frame: 0, playing: false, undo: [], redo: [], findings: [], dirty: false, checkTimer: null, drag: null,
  completion: {options: [], active: 0, prefix: ""}, proposalTimer: null,
};

// ---- the API ------------------------------------------------------------------------------------------------

async function api(path, options = {}) {
  const init = {...options, headers: {"X-Rsdata-Token": TOKEN, ...(options.headers || {})}};
  if (init.body && typeof init.body !== "string") {
    init.body = JSON.stringify(init.body);
    init.headers["Content-Type"] = "application/json";
  }
  const response = await fetch(path, init);
  let data = null;
  try { data = await response.json(); } catch (_e) { data = {}; }
  return {ok: response.ok, status: response.status, data};
}

function frameUrl(stream, index) {
  return `api/episodes/${encodeURIComponent(state.ep.id)}/frames/${stream}/${index}.jpg?token=${encodeURIComponent(TOKEN)}`;
}

function status(text, kind = "") {
  const el = $("#status");
  el.textContent = text;
  el.className = kind;
}

// ---- the episodes list --------------------------------------------------------------------------------------

async function loadEpisodes() {
  const {ok, data} = await api("api/episodes");
  if (!ok) { status(data.error || "cannot list the episodes", "error"); return; }
  state.episodes = data.episodes;
  $("#dataset").textContent = data.dataset;
  $("#annotator").textContent = `annotator: ${data.annotator}`;
  renderEpisodes();
}

function renderEpisodes() {
  const filter = $("#filter").value.trim().toLowerCase();
  const onlyOpen = $("#only-open").checked;
  const rows = state.episodes
    .filter((e) => !filter || e.id.toLowerCase().includes(filter) || (e.task || "").toLowerCase().includes(filter))
    .filter((e) => !onlyOpen || e.findings > 0 || e.labelled < 1)
    .sort((a, b) => (a[state.sortKey] > b[state.sortKey] ? 1 : a[state.sortKey] < b[state.sortKey] ? -1 : 0) * state.sortDir);
  const body = $("#episodes tbody");
  body.replaceChildren(...rows.map((e) => {
    const tr = document.createElement("tr");
    tr.dataset.id = e.id;
    const cells = [e.id, e.frames, e.duration_s.toFixed(1), null, `${e.findings}${e.errors ? ` (${e.errors} errors)` : ""}`,
                   e.gaps ? `${e.gaps} (${e.dropped} dropped)` : "0", e.revision];
    cells.forEach((value, k) => {
      const td = document.createElement("td");
      if (k === 3) {
        const bar = document.createElement("span"); bar.className = "bar";
        const fill = document.createElement("i"); fill.style.width = `${Math.round(e.labelled * 100)}%`;
        bar.append(fill); td.append(bar, `${Math.round(e.labelled * 100)}%`);
      } else { td.textContent = String(value); }
      if (k > 0) td.className = "num";
      tr.append(td);
    });
    tr.addEventListener("click", () => openEpisode(e.id));
    return tr;
  }));
  document.querySelectorAll("#episodes th").forEach((th) => {
    th.className = th.dataset.key === state.sortKey ? (state.sortDir > 0 ? "sorted-asc" : "sorted-desc") : "";
  });
}

// ---- opening an episode -------------------------------------------------------------------------------------

async function openEpisode(id) {
  const {ok, data} = await api(`api/episodes/${encodeURIComponent(id)}`);
  if (!ok) { status(data.error || "cannot open the episode", "error"); return; }
  state.ep = data;
  state.segments = data.segments.map(({type, start, end, text, provenance}) => ({type, start, end, text, provenance}));
  state.undo = []; state.redo = []; state.selected = null; state.dirty = false; state.proposals = [];
  const saved = localStorage.getItem(draftKey());
  if (saved) {
    try {
      const draft = JSON.parse(saved);
      if (draft.revision === data.revision && Array.isArray(draft.segments)) {
        state.segments = draft.segments; state.dirty = true;
        status("restored your unsaved draft of this revision");
      }
    } catch (_e) { localStorage.removeItem(draftKey()); }
  }
  $("#list-view").hidden = true; $("#episode-view").hidden = false;
  for (const b of ["#back", "#save", "#undo", "#redo"]) $(b).hidden = false;
  $("#episode-title").textContent = `${data.id} · revision ${data.revision}`;
  $("#scrub").max = String(data.frames - 1);
  $("#frame-count").textContent = String(data.frames);
  $("#depth-figure").hidden = !data.depth;
  $("#stale").hidden = true;
  history.replaceState(null, "", `?token=${encodeURIComponent(TOKEN)}#${encodeURIComponent(data.id)}`);
  buildTracks();
  renderHistory(data.history);
  if (data.joints) loadJoints(); else $("#joints").hidden = true;
  loadProposals();
  seek(0);
  renderTimeline();
  scheduleCheck(0);
  $("#timeline").focus();
}

function draftKey() { return `rsdata-label:${state.ep.id}`; }

function buildTracks() {
  const tracks = $("#tracks");
  const types = [...state.ep.types];
  tracks.replaceChildren(...types.map((type) => trackElement(type, false)), trackElement("command", true));
}

function trackElement(type, proposed) {
  const el = document.createElement("div");
  el.className = proposed ? "track proposed" : "track";
  el.dataset.type = type;
  if (proposed) el.dataset.proposed = "1";
  const name = document.createElement("span");
  name.className = "name";
  name.textContent = proposed ? "proposed (model)" : type;
  el.append(name);
  if (!proposed) el.addEventListener("mousedown", (ev) => startCreate(ev, type));
  return el;
}

// ---- frames: numbers, indices, the player -------------------------------------------------------------------

function indexOfNumber(number) {  // the first storage index whose frame number is >= number
  const nums = state.ep.numbers;
  let lo = 0, hi = nums.length - 1;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (nums[mid] < number) lo = mid + 1; else hi = mid; }
  return lo;
}
const numberAt = (index) => state.ep.numbers[Math.max(0, Math.min(state.ep.numbers.length - 1, index))];

function seek(index) {
  const n = state.ep.frames;
  state.frame = Math.max(0, Math.min(n - 1, index));
  const i = state.frame;
  $("#color").src = frameUrl("color", i);
  if (state.ep.depth) $("#depth").src = frameUrl("depth", i);
  $("#scrub").value = String(i);
  $("#frame-index").textContent = String(i);
  $("#frame-number").textContent = String(state.ep.numbers[i]);
  $("#frame-time").textContent = state.ep.times_ms[i].toFixed(1);
  const gap = state.ep.gaps[i];
  $("#frame-gap").hidden = !gap;
  $("#frame-gap").textContent = gap ? `⚠ ${gap} frame(s) dropped before this one` : "";
  placePlayhead();
  drawJoints();
}

function togglePlay() {
  state.playing = !state.playing;
  $("#play").textContent = state.playing ? "⏸" : "▶";
  if (!state.playing) return;
  const startWall = performance.now();
  const startMedia = state.ep.times_ms[state.frame];
  let waiting = false;
  const step = () => {
    if (!state.playing) return;
    const target = startMedia + (performance.now() - startWall);
    let i = state.frame;
    while (i + 1 < state.ep.frames && state.ep.times_ms[i + 1] <= target) i += 1;
    if (i >= state.ep.frames - 1 && state.frame >= state.ep.frames - 1) { togglePlay(); return; }
    if (i !== state.frame && !waiting) {
      waiting = true;
      const img = $("#color");
      const done = () => { waiting = false; img.removeEventListener("load", done); img.removeEventListener("error", done); };
      img.addEventListener("load", done); img.addEventListener("error", done);
      seek(i);
    }
    requestAnimationFrame(step);
  };
  requestAnimationFrame(step);
}

// ---- the joint plot -----------------------------------------------------------------------------------------

async function loadJoints() {
  const {ok, data} = await api(`api/episodes/${encodeURIComponent(state.ep.id)}/joints`);
  state.joints = ok && data.names.length ? data : null;
  $("#joints").hidden = !state.joints;
  drawJoints();
}

function drawJoints() {
  const canvas = $("#joints");
  if (!state.joints || canvas.hidden) return;
  const w = canvas.width = canvas.clientWidth || 800, h = canvas.height;
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, w, h);
  const {index, position, names} = state.joints;
  const n = state.ep.frames;
  const colours = ["#2563eb", "#16a34a", "#dc2626", "#9333ea", "#ea580c", "#0891b2", "#4b5563"];
  names.forEach((_name, j) => {
    const values = position.map((p) => p[j]).filter((v) => v !== null);
    if (!values.length) return;
    const lo = Math.min(...values), hi = Math.max(...values), span = hi - lo || 1;
    ctx.strokeStyle = colours[j % colours.length];
    ctx.beginPath();
    let pen = false;
    position.forEach((p, k) => {
      if (p[j] === null) { pen = false; return; }
      const x = (index[k] / Math.max(1, n - 1)) * w, y = h - 4 - ((p[j] - lo) / span) * (h - 8);
      if (pen) ctx.lineTo(x, y); else ctx.moveTo(x, y);
      pen = true;
    });
    ctx.stroke();
  });
  ctx.fillStyle = "#ef4444";
  ctx.fillRect((state.frame / Math.max(1, n - 1)) * w - 1, 0, 2, h);
  ctx.fillStyle = "#67717d";
  ctx.fillText(`joints: ${names.join(", ")}`, 4, 12);
}

// ---- the timeline -------------------------------------------------------------------------------------------

function trackWidth() { return $("#tracks").clientWidth || 1; }
function xOfIndex(index) { return (index / Math.max(1, state.ep.frames)) * trackWidth(); }
function indexOfX(x) { return Math.max(0, Math.min(state.ep.frames - 1, Math.floor((x / trackWidth()) * state.ep.frames))); }

function placePlayhead() {
  const x = xOfIndex(state.frame + 0.5);
  $("#playhead").style.left = `${x}px`;
}

function drawRuler() {
  const canvas = $("#ruler");
  const w = canvas.width = canvas.clientWidth || 800, h = canvas.height;
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, w, h);
  ctx.fillStyle = "#67717d"; ctx.font = "10px sans-serif";
  const n = state.ep.frames, steps = Math.max(1, Math.round(n / 10));
  for (let i = 0; i < n; i += steps) {
    const x = xOfIndex(i);
    ctx.fillRect(x, h - 5, 1, 5);
    ctx.fillText(String(state.ep.numbers[i]), x + 2, 9);
  }
  ctx.fillStyle = "#c62828";  // dropped frames
  for (const i of Object.keys(state.ep.gaps)) ctx.fillRect(xOfIndex(Number(i)) - 1, 0, 3, h);
}

function segmentElement(seg, kind, index) {
  const el = document.createElement("div");
  el.className = "seg";
  el.dataset.kind = kind; el.dataset.index = String(index);
  el.dataset.start = String(seg.start); el.dataset.end = String(seg.end);
  const left = xOfIndex(indexOfNumber(seg.start)), right = xOfIndex(indexOfNumber(seg.end) + 1);
  el.style.left = `${left}px`; el.style.width = `${Math.max(3, right - left)}px`;
  el.textContent = seg.text || "(no text)";
  el.title = `${seg.type} ${seg.start}–${seg.end}: ${seg.text} [${seg.provenance}]`;
  const sel = state.selected;
  if (sel && sel.kind === kind && sel.index === index) el.classList.add("selected");
  const own = state.findings.filter((f) => f.segment && f.segment.type === seg.type && f.segment.start === seg.start && f.segment.end === seg.end);
  if (kind === "draft" && own.some((f) => f.severity === "error")) el.classList.add("has-error");
  else if (kind === "draft" && own.length) el.classList.add("has-warning");
  for (const side of ["l", "r"]) {
    const edge = document.createElement("span");
    edge.className = `edge ${side}`;
    edge.addEventListener("mousedown", (ev) => startDrag(ev, kind, index, side === "l" ? "start" : "end"));
    el.append(edge);
  }
  el.addEventListener("mousedown", (ev) => startDrag(ev, kind, index, "move"));
  return el;
}

function renderTimeline() {
  if (!state.ep) return;
  drawRuler();
  document.querySelectorAll("#tracks .track").forEach((track) => {
    track.querySelectorAll(".seg").forEach((s) => s.remove());
    if (track.dataset.proposed) {
      state.proposals.forEach((seg, k) => track.append(segmentElement(seg, "proposal", k)));
    } else {
      state.segments.forEach((seg, k) => { if (seg.type === track.dataset.type) track.append(segmentElement(seg, "draft", k)); });
    }
  });
  placePlayhead();
  renderEditor();
  $("#save").classList.toggle("dirty", state.dirty);
  $("#undo").disabled = !state.undo.length; $("#redo").disabled = !state.redo.length;
}

// ---- editing: every change goes through change(), which keeps undo and re-checks ----------------------------

function overlaps(segments, candidate, skip) {
  return segments.find((s, k) => k !== skip && s.type === candidate.type && s.start <= candidate.end && candidate.start <= s.end);
}

function change(mutator, message) {
  const before = JSON.stringify(state.segments);
  const next = JSON.parse(before);
  const result = mutator(next);
  if (result === false) return false;
  const clash = next.find((s, k) => overlaps(next, s, k));
  if (clash) { status(`refused: ${clash.type} ${clash.start}–${clash.end} would overlap another segment`, "error"); return false; }
  state.undo.push(before); state.redo = [];
  state.segments = next; state.dirty = true;
  localStorage.setItem(draftKey(), JSON.stringify({revision: state.ep.revision, segments: next}));
  if (message) status(message);
  renderTimeline();
  scheduleCheck();
  return true;
}

function restore(from, to) {
  if (!from.length) return;
  to.push(JSON.stringify(state.segments));
  state.segments = JSON.parse(from.pop());
  state.dirty = true; state.selected = null;
  localStorage.setItem(draftKey(), JSON.stringify({revision: state.ep.revision, segments: state.segments}));
  renderTimeline(); scheduleCheck();
}

function startCreate(ev, type) {
  if (ev.button !== 0 || ev.target.closest(".seg")) return;
  ev.preventDefault();
  const rect = ev.currentTarget.getBoundingClientRect();
  const anchor = indexOfX(ev.clientX - rect.left);
  const ghost = document.createElement("div");
  ghost.className = "seg"; ghost.style.opacity = "0.5"; ev.currentTarget.append(ghost);
  const show = (a, b) => { ghost.style.left = `${xOfIndex(a)}px`; ghost.style.width = `${Math.max(3, xOfIndex(b + 1) - xOfIndex(a))}px`; };
  show(anchor, anchor);
  state.drag = {
    move: (e) => { const i = indexOfX(e.clientX - rect.left); show(Math.min(anchor, i), Math.max(anchor, i)); },
    up: (e) => {
      ghost.remove();
      const i = indexOfX(e.clientX - rect.left);
      const seg = {type, start: numberAt(Math.min(anchor, i)), end: numberAt(Math.max(anchor, i)), text: "", provenance: "annotated"};
      if (change((segs) => { segs.push(seg); }, `new ${type} segment ${seg.start}–${seg.end}: type its label`)) {
        select("draft", state.segments.indexOf(state.segments.find((s) => s.start === seg.start && s.type === type)));
        $("#sel-text").focus();
      }
    },
  };
}

function startDrag(ev, kind, index, mode) {
  if (ev.button !== 0) return;
  ev.stopPropagation(); ev.preventDefault();
  select(kind, index);
  if (kind !== "draft") return;
  const rect = $("#tracks").getBoundingClientRect();
  const origin = indexOfX(ev.clientX - rect.left);
  const seg = state.segments[index];
  const a0 = indexOfNumber(seg.start), b0 = indexOfNumber(seg.end);
  const target = ev.currentTarget.closest(".seg");
  const span = (e) => {
    const d = indexOfX(e.clientX - rect.left) - origin;
    const last = state.ep.frames - 1;
    if (mode === "move") { const dd = Math.max(-a0, Math.min(last - b0, d)); return [a0 + dd, b0 + dd]; }
    if (mode === "start") return [Math.min(b0, Math.max(0, a0 + d)), b0];
    return [a0, Math.max(a0, Math.min(last, b0 + d))];
  };
  state.drag = {
    move: (e) => {
      const [a, b] = span(e);
      target.style.left = `${xOfIndex(a)}px`; target.style.width = `${Math.max(3, xOfIndex(b + 1) - xOfIndex(a))}px`;
    },
    up: (e) => {
      const [a, b] = span(e);
      if (a === a0 && b === b0) { renderTimeline(); return; }
      if (!change((segs) => { segs[index].start = numberAt(a); segs[index].end = numberAt(b); },
                  `${mode === "move" ? "moved" : "resized"} to ${numberAt(a)}–${numberAt(b)}`)) renderTimeline();
    },
  };
}

document.addEventListener("mousemove", (e) => { if (state.drag) state.drag.move(e); });
document.addEventListener("mouseup", (e) => { if (state.drag) { const d = state.drag; state.drag = null; d.up(e); } });

function select(kind, index) {
  state.selected = index === null || index < 0 ? null : {kind, index};
  renderTimeline();
}

function selectedSegment() {
  const sel = state.selected;
  if (!sel) return null;
  return (sel.kind === "draft" ? state.segments : state.proposals)[sel.index] || null;
}

function renderEditor() {
  const seg = selectedSegment();
  $("#editor").hidden = !seg;
  if (!seg) return;
  const proposal = state.selected.kind === "proposal";
  $("#sel-type").textContent = proposal ? "proposal" : seg.type;
  $("#sel-start").value = String(seg.start); $("#sel-end").value = String(seg.end);
  if (document.activeElement !== $("#sel-text")) $("#sel-text").value = seg.text;
  $("#sel-prov").textContent = seg.provenance || "from a label file";
  $("#accept").hidden = !proposal; $("#reject").hidden = !proposal; $("#delete").hidden = proposal;
}

function setText(text) {
  const sel = state.selected;
  if (!sel) return;
  const clean = text.trim().split(/\s+/).filter(Boolean).join(" ");
  if (sel.kind === "proposal") { state.proposals[sel.index].text = clean; renderTimeline(); return; }
  if (state.segments[sel.index].text === clean) return;
  change((segs) => { segs[sel.index].text = clean; segs[sel.index].provenance = "annotated"; }, "label changed");
}

function setRange(which, value) {
  const sel = state.selected;
  if (!sel || sel.kind !== "draft" || !Number.isInteger(value)) return;
  const seg = state.segments[sel.index];
  const next = {...seg, [which]: value};
  if (next.start > next.end || next.start < state.ep.numbers[0] || next.end > state.ep.numbers[state.ep.numbers.length - 1]) {
    status(`refused: ${next.start}–${next.end} is not a range of this episode's frames`, "error"); renderEditor(); return;
  }
  if (!change((segs) => { segs[sel.index][which] = value; }, `${which} set to ${value}`)) renderEditor();
}

function newAtPlayhead() {
  const type = state.selected && state.selected.kind === "draft" ? state.segments[state.selected.index].type : "command";
  const a = state.frame, b = Math.min(state.ep.frames - 1, state.frame + Math.max(0, Math.round(state.ep.fps) - 1));
  const seg = {type, start: numberAt(a), end: numberAt(b), text: "", provenance: "annotated"};
  if (change((segs) => { segs.push(seg); }, `new ${type} segment ${seg.start}–${seg.end}`)) {
    select("draft", state.segments.findIndex((s) => s.type === type && s.start === seg.start));
    $("#sel-text").focus();
  }
}

function split() {
  const sel = state.selected;
  if (!sel || sel.kind !== "draft") return;
  const seg = state.segments[sel.index], at = numberAt(state.frame);
  if (at <= seg.start || at > seg.end) { status("move the playhead inside the segment to split it", "error"); return; }
  const previous = state.ep.numbers[state.frame - 1];
  change((segs) => { segs.push({...seg, start: at}); segs[sel.index].end = previous; }, `split at ${at}`);
}

function merge() {
  const sel = state.selected;
  if (!sel || sel.kind !== "draft") return;
  const seg = state.segments[sel.index];
  const next = state.segments.map((s, k) => [s, k]).filter(([s]) => s.type === seg.type && s.start > seg.end)
    .sort((x, y) => x[0].start - y[0].start)[0];
  if (!next) { status("no later segment on this track to merge with", "error"); return; }
  change((segs) => { segs[sel.index].end = next[0].end; segs.splice(next[1], 1); },
         `merged with ${next[0].start}–${next[0].end} (the label of the first is kept)`);
  state.selected = {kind: "draft", index: state.segments.findIndex((s) => s.type === seg.type && s.start === seg.start)};
  renderTimeline();
}

function nudge(delta) {
  const sel = state.selected;
  if (!sel || sel.kind !== "draft") return;
  const seg = state.segments[sel.index];
  const a = indexOfNumber(seg.start) + delta, b = indexOfNumber(seg.end) + delta;
  if (a < 0 || b >= state.ep.frames) return;
  change((segs) => { segs[sel.index].start = numberAt(a); segs[sel.index].end = numberAt(b); }, `moved to ${numberAt(a)}–${numberAt(b)}`);
}

function remove() {
  const sel = state.selected;
  if (!sel || sel.kind !== "draft") return;
  change((segs) => { segs.splice(sel.index, 1); }, "segment deleted");
  select(null, null);
}

// ---- proposals ----------------------------------------------------------------------------------------------

async function loadProposals() {
  const id = state.ep.id;
  const {ok, data} = await api(`api/episodes/${encodeURIComponent(id)}/proposals`);
  if (!ok || !state.ep || state.ep.id !== id) return;
  showProposals(data);
}

function showProposals(data) {
  clearTimeout(state.proposalTimer);
  const label = $("#proposals-status");
  $("#run-model").hidden = data.status !== "idle";
  if (data.status === "none") label.textContent = "no pre-labels (start with --predictions or --checkpoint)";
  else if (data.status === "running") {
    label.textContent = `the model is running on the episode: ${Math.round(data.progress * 100)}%`;
    state.proposalTimer = setTimeout(loadProposals, 500);
  } else if (data.status === "failed") label.textContent = `the model failed: ${data.error}`;
  else if (data.status === "idle") label.textContent = `checkpoint ${data.source}`;
  else label.textContent = `${data.segments.length} proposal(s) from ${data.source}: select one to accept, edit or reject`;
  if (data.status === "done") {
    const taken = (p) => state.segments.some((s) => s.type === p.type && s.start === p.start && s.end === p.end && s.text === p.text);
    state.proposals = data.segments.filter((p) => !taken(p));
  }
  $("#accept-all").hidden = !state.proposals.length;
  renderTimeline();
}

function accept(index) {
  const p = state.proposals[index];
  const seg = {type: p.type, start: p.start, end: p.end, text: p.text, provenance: "predicted-accepted"};
  if (change((segs) => { segs.push(seg); }, `accepted ${seg.start}–${seg.end}: ${seg.text}`)) {
    state.proposals.splice(index, 1);
    select("draft", state.segments.findIndex((s) => s.type === seg.type && s.start === seg.start));
    $("#accept-all").hidden = !state.proposals.length;
    return true;
  }
  return false;
}

// ---- checks and autocomplete --------------------------------------------------------------------------------

function scheduleCheck(delay = 250) {
  clearTimeout(state.checkTimer);
  state.checkTimer = setTimeout(runCheck, delay);
}

let checkSeq = 0;
async function runCheck() {
  if (!state.ep) return;
  const seq = ++checkSeq;
  const segments = state.segments.filter((s) => s.text);
  const {ok, data} = await api(`api/episodes/${encodeURIComponent(state.ep.id)}/check`, {method: "POST", body: {segments}});
  if (seq !== checkSeq) return;  // a newer check was sent: this answer is about segments that have changed since
  if (!ok) { status(data.error || "the check failed", "error"); return; }
  state.findings = data.findings;
  const list = $("#findings");
  const untexted = state.segments.filter((s) => !s.text).length;
  const items = data.findings.map((f) => {
    const li = document.createElement("li");
    li.className = f.severity;
    const where = f.segment ? `${f.segment.type} ${f.segment.start}–${f.segment.end}: ` : f.frame !== null ? `frame ${f.frame}: ` : "";
    li.append(`${f.severity} [${f.check}] ${where}${f.message}`);
    if (f.hint) { const hint = document.createElement("span"); hint.className = "hint"; hint.textContent = ` — ${f.hint}`; li.append(hint); }
    if (f.fix && f.segment) {
      const button = document.createElement("button");
      button.className = "fix";
      button.textContent = `Fix: ${f.fix}`;
      button.addEventListener("click", () => applyFix(f));
      li.append(button);
    }
    if (f.segment) li.addEventListener("dblclick", () => seek(indexOfNumber(f.segment.start)));
    return li;
  });
  if (untexted) { const li = document.createElement("li"); li.className = "warning"; li.textContent = `${untexted} segment(s) have no label yet (not checked, not saved)`; items.unshift(li); }
  if (!items.length) { const li = document.createElement("li"); li.className = "clean"; li.textContent = "no findings"; items.push(li); }
  list.replaceChildren(...items);
  if (!state.drag) renderTimeline();  // never redraw under a drag in progress
}

function applyFix(f) {
  const k = state.segments.findIndex((s) => s.type === f.segment.type && s.start === f.segment.start && s.end === f.segment.end);
  if (k < 0) return;
  change((segs) => { segs[k].text = f.fix; }, `applied: ${f.fix}`);
  if (state.selected && state.selected.kind === "draft" && state.selected.index === k) $("#sel-text").value = f.fix;
}

let completeSeq = 0;
async function complete() {
  const input = $("#sel-text");
  const text = input.value.slice(0, input.selectionStart ?? input.value.length);
  const seq = ++completeSeq;
  const {ok, data} = await api(`api/complete?text=${encodeURIComponent(text)}`);
  if (!ok || seq !== completeSeq) return;
  state.completion = {options: data.options, active: 0, prefix: data.prefix};
  $("#slot").textContent = data.slot === "end" ? "complete" : `next: ${data.slot}`;
  const list = $("#complete");
  list.replaceChildren(...data.options.map((option, k) => {
    const li = document.createElement("li");
    li.textContent = option;
    if (k === 0) li.className = "active";
    li.addEventListener("mousedown", (e) => { e.preventDefault(); takeCompletion(k); });
    return li;
  }));
  list.hidden = !data.options.length || document.activeElement !== input;
}

function takeCompletion(k) {
  const option = state.completion.options[k];
  if (option === undefined) return;
  const input = $("#sel-text");
  input.value = `${state.completion.prefix ? `${state.completion.prefix} ` : ""}${option} `;
  input.setSelectionRange(input.value.length, input.value.length);
  complete();
}

function moveCompletion(delta) {
  const c = state.completion;
  if (!c.options.length) return;
  c.active = (c.active + delta + c.options.length) % c.options.length;
  [...$("#complete").children].forEach((li, k) => li.classList.toggle("active", k === c.active));
}

// ---- saving and history -------------------------------------------------------------------------------------

async function save() {
  if (!state.ep) return;
  const untexted = state.segments.filter((s) => !s.text).length;
  if (untexted) { status(`${untexted} segment(s) have no label: type one or delete them before saving`, "error"); return; }
  status("saving…");
  const {ok, status: code, data} = await api(`api/episodes/${encodeURIComponent(state.ep.id)}/save`,
    {method: "POST", body: {revision: state.ep.revision, segments: state.segments}});
  if (code === 409) {
    $("#stale-text").textContent = `Not saved: ${data.error}`;
    $("#stale").hidden = false;
    status("not saved: the episode changed since you loaded it", "error");
    return;
  }
  if (!ok) { status(`not saved: ${data.error}`, "error"); return; }
  localStorage.removeItem(draftKey());
  state.ep.revision = data.revision; state.dirty = false;
  $("#episode-title").textContent = `${state.ep.id} · revision ${data.revision}`;
  renderHistory(data.history);
  status(`saved revision ${data.revision} (${data.segments} segments)`, "ok");
  renderTimeline();
}

function renderHistory(history) {
  const list = $("#history");
  const items = [...history].reverse().map((h) => {
    const li = document.createElement("li");
    li.textContent = `revision ${h.revision} · ${h.annotator} · ${h.time} · ${h.segments} segments`;
    return li;
  });
  if (!items.length) { const li = document.createElement("li"); li.textContent = "no saves from the workbench yet"; items.push(li); }
  list.replaceChildren(...items);
}

// ---- wiring -------------------------------------------------------------------------------------------------

function inText(e) { return e.target instanceof HTMLInputElement && e.target.type !== "range" && e.target.type !== "checkbox"; }

document.addEventListener("keydown", (e) => {
  if (!state.ep || $("#episode-view").hidden) return;
  const ctrl = e.ctrlKey || e.metaKey;
  if (ctrl && e.key.toLowerCase() === "s") { e.preventDefault(); save(); return; }
  if (inText(e)) return;
  if (ctrl && e.key.toLowerCase() === "z") { e.preventDefault(); if (e.shiftKey) restore(state.redo, state.undo); else restore(state.undo, state.redo); return; }
  if (ctrl && e.key.toLowerCase() === "y") { e.preventDefault(); restore(state.redo, state.undo); return; }
  const step = e.shiftKey ? 10 : 1;
  const keys = {
    ArrowRight: () => (e.altKey ? nudge(step) : seek(state.frame + step)),
    ArrowLeft: () => (e.altKey ? nudge(-step) : seek(state.frame - step)),
    Home: () => seek(0), End: () => seek(state.ep.frames - 1), " ": togglePlay,
    n: newAtPlayhead, N: newAtPlayhead, s: split, S: split, m: merge, M: merge, Delete: remove, Backspace: remove,
    "[": () => setRange("start", numberAt(state.frame)), "]": () => setRange("end", numberAt(state.frame)),
    Escape: () => select(null, null),
  };
  if (keys[e.key]) { e.preventDefault(); keys[e.key](); }
});

function wire() {
  $("#filter").addEventListener("input", renderEpisodes);
  $("#only-open").addEventListener("change", renderEpisodes);
  document.querySelectorAll("#episodes th").forEach((th) => th.addEventListener("click", () => {
    state.sortDir = state.sortKey === th.dataset.key ? -state.sortDir : 1;
    state.sortKey = th.dataset.key; renderEpisodes();
  }));
  $("#back").addEventListener("click", () => {
    if (state.dirty && !confirm("Leave this episode? Your unsaved draft stays in this browser for its revision.")) return;
    state.playing = false; state.ep = null;
    $("#episode-view").hidden = true; $("#list-view").hidden = false;
    for (const b of ["#back", "#save", "#undo", "#redo"]) $(b).hidden = true;
    $("#episode-title").textContent = ""; $("#stale").hidden = true;
    loadEpisodes();
  });
  $("#save").addEventListener("click", save);
  $("#undo").addEventListener("click", () => restore(state.undo, state.redo));
  $("#redo").addEventListener("click", () => restore(state.redo, state.undo));
  $("#reload").addEventListener("click", () => { localStorage.removeItem(draftKey()); openEpisode(state.ep.id); });
  $("#keep").addEventListener("click", () => { $("#stale").hidden = true; });
  $("#play").addEventListener("click", togglePlay);
  $("#scrub").addEventListener("input", (e) => seek(Number(e.target.value)));
  $("#ruler").addEventListener("mousedown", (e) => seek(indexOfX(e.clientX - e.target.getBoundingClientRect().left)));
  $("#sel-start").addEventListener("change", (e) => setRange("start", Number(e.target.value)));
  $("#sel-end").addEventListener("change", (e) => setRange("end", Number(e.target.value)));
  $("#delete").addEventListener("click", remove);
  $("#accept").addEventListener("click", () => { if (state.selected) accept(state.selected.index); });
  $("#reject").addEventListener("click", () => {
    if (!state.selected) return;
    state.proposals.splice(state.selected.index, 1); select(null, null); status("proposal rejected");
  });
  $("#accept-all").addEventListener("click", () => {
    let k = 0;
    while (k < state.proposals.length) { if (!accept(k)) k += 1; }  // one that would overlap stays proposed
  });
  $("#run-model").addEventListener("click", async () => {
    const {data} = await api(`api/episodes/${encodeURIComponent(state.ep.id)}/predict`, {method: "POST"});
    showProposals(data);
  });
  const text = $("#sel-text");
  text.addEventListener("input", complete);
  text.addEventListener("focus", complete);
  text.addEventListener("blur", () => { $("#complete").hidden = true; setText(text.value); });
  text.addEventListener("keydown", (e) => {
    const open = !$("#complete").hidden;
    if (e.key === "ArrowDown" && open) { e.preventDefault(); moveCompletion(1); }
    else if (e.key === "ArrowUp" && open) { e.preventDefault(); moveCompletion(-1); }
    else if (e.key === "Tab" && open) { e.preventDefault(); takeCompletion(state.completion.active); }
    else if (e.key === "Enter") {
      e.preventDefault();
      if (open && state.completion.options.length && !text.value.endsWith(" ")) { takeCompletion(state.completion.active); return; }
      $("#complete").hidden = true; setText(text.value); $("#timeline").focus();
    } else if (e.key === "Escape") { $("#complete").hidden = true; $("#timeline").focus(); }
  });
  window.addEventListener("resize", () => { renderTimeline(); drawJoints(); });
  window.addEventListener("beforeunload", (e) => { if (state.dirty) e.preventDefault(); });
}

wire();
loadEpisodes().then(() => {
  const wanted = decodeURIComponent(location.hash.slice(1));
  if (wanted && state.episodes.some((e) => e.id === wanted)) openEpisode(wanted);
});

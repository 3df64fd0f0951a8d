// The review page: one scene, its candidates on the patch grid, and the decision.
// User text (descriptions, names) is only ever set with textContent.
"use strict";

const CATEGORIES = [
  ["vehicle", "Vehicle"],
  ["traffic_light", "Traffic light"],
  ["stop_sign", "Stop sign"],
  ["pedestrian", "Pedestrian"],
  ["bicycle", "Bicycle"],
  ["other", "Other"],
];
const UNDO_KEY = "focusdrive-undo";

const view = { item: null, cell: null, candidateId: null, extra: [], busy: false };
const $ = (id) => document.getElementById(id);

function undoStack() {
  try { return JSON.parse(sessionStorage.getItem(UNDO_KEY) || "[]"); } catch (_) { return []; }
}
function setUndoStack(stack) { sessionStorage.setItem(UNDO_KEY, JSON.stringify(stack.slice(-50))); }

function say(text, kind) {
  const m = $("message");
  m.textContent = text;
  m.className = "message " + (kind || "");
}

function cellText(cell) {
  if (cell === null || cell === undefined) return "none — click a patch";
  const cols = view.item.grid_cols;
  return `cell ${cell} (row ${Math.floor(cell / cols)}, column ${cell % cols})`;
}

function cellRect(cell) {
  const it = view.item;
  const w = it.image_width / it.grid_cols, h = it.image_height / it.grid_rows;
  return { x: (cell % it.grid_cols) * w, y: Math.floor(cell / it.grid_cols) * h, w, h };
}

function placeCell(rectEl, cell) {
  if (cell === null || cell === undefined) { rectEl.setAttribute("width", 0); return; }
  const r = cellRect(cell);
  rectEl.setAttribute("x", r.x); rectEl.setAttribute("y", r.y);
  rectEl.setAttribute("width", r.w); rectEl.setAttribute("height", r.h);
}

function setCell(cell) {
  view.cell = cell;
  placeCell($("selected-cell"), cell);
  $("cell").textContent = cellText(cell);
  $("overlay").dataset.selectedCell = cell === null ? "" : String(cell);
}

function cellAt(event) {
  const it = view.item;
  const box = $("overlay").getBoundingClientRect();
  const fx = (event.clientX - box.left) / box.width, fy = (event.clientY - box.top) / box.height;
  if (fx < 0 || fx > 1 || fy < 0 || fy > 1) return null;
  const col = Math.min(it.grid_cols - 1, Math.floor(fx * it.grid_cols));
  const row = Math.min(it.grid_rows - 1, Math.floor(fy * it.grid_rows));
  return row * it.grid_cols + col;
}

function chooseCandidate(c) {
  view.candidateId = c ? c.id : null;
  if (c) {
    $("category").value = c.category;
    $("description").value = c.description;
    if (c.cell !== null) setCell(c.cell);
  }
  for (const li of $("candidates").children) li.classList.toggle("chosen", c && li.dataset.id === String(c.id));
  for (const r of $("boxes").querySelectorAll("rect")) r.classList.toggle("chosen", c && r.dataset.id === String(c.id));
}

function drawOverlay() {
  const it = view.item;
  const svg = $("overlay");
  svg.setAttribute("viewBox", `0 0 ${it.image_width} ${it.image_height}`);
  const grid = $("grid");
  grid.replaceChildren();
  for (let c = 1; c < it.grid_cols; c++) {
    const x = c * it.image_width / it.grid_cols;
    grid.appendChild(svgEl("line", { x1: x, y1: 0, x2: x, y2: it.image_height }));
  }
  for (let r = 1; r < it.grid_rows; r++) {
    const y = r * it.image_height / it.grid_rows;
    grid.appendChild(svgEl("line", { x1: 0, y1: y, x2: it.image_width, y2: y }));
  }
  $("ego-path").setAttribute("points", it.ego_path.map((p) => p.join(",")).join(" "));
  const boxes = $("boxes");
  boxes.replaceChildren();
  it.candidates.forEach((c, i) => {
    if (!c.image_box) return;
    const [u0, v0, u1, v1] = c.image_box;
    boxes.appendChild(svgEl("rect", { x: u0, y: v0, width: u1 - u0, height: v1 - v0, class: c.source, "data-id": c.id }));
    const label = svgEl("text", { x: u0 + 2, y: Math.max(14, v0 - 3) });
    label.textContent = String(i + 1);
    boxes.appendChild(label);
  });
}

function drawPanel() {
  const it = view.item;
  $("title").textContent = `Scene ${it.token} · pass ${it.pass} of ${it.passes}`;
  const status = $("status");
  status.textContent = `${it.status} (version ${it.version})`;
  status.className = "status-" + it.status;
  $("decided-by").textContent = it.decided_by_name ? `${it.decided_by_name}, ${it.decided_at}` : "–";
  $("plan").textContent = it.plan || "–";
  $("grid-size").textContent = `${it.grid_rows} × ${it.grid_cols} patches`;
  const list = $("candidates");
  list.replaceChildren();
  it.candidates.forEach((c) => {
    const li = el("li");
    li.dataset.id = String(c.id);
    li.appendChild(el("span", c.description, "what"));
    const cues = [c.source.replace("_", " "), c.rule, c.relative_position, "score " + c.score.toFixed(2)];
    if (c.ttc_s !== null) cues.push("TTC " + c.ttc_s.toFixed(1) + " s");
    if (c.pet_s !== null) cues.push("PET " + c.pet_s.toFixed(1) + " s");
    if (!c.active) cues.push("no longer proposed");
    li.appendChild(el("div", cues.join(" · "), "meta"));
    li.addEventListener("click", () => chooseCandidate(c));
    list.appendChild(li);
  });
  if (it.candidates.length === 0) list.appendChild(el("li", "none"));
}

async function drawHistory() {
  const it = view.item;
  const r = await api("GET", `/api/items/${encodeURIComponent(it.token)}/${it.pass}/history`);
  const list = $("history");
  list.replaceChildren();
  if (!r.ok) return;
  for (const e of r.data) {
    const further = (e.after.extra_foci || []).length;
    const what = e.after.status === "accepted"
      ? `${e.after.category}: ${e.after.description}` + (further ? ` (+${further} further)` : "")
      : e.after.status;
    list.appendChild(el("li", `${e.at} ${e.annotator} ${e.action} → ${what}`));
  }
}

// The further foci, in order, each with buttons to move it up or down or remove it.
function drawExtra() {
  $("extra-box").hidden = session.maxFoci < 2;
  $("extra-limit").textContent = String(session.maxFoci - 1);
  $("add-extra").disabled = view.extra.length >= session.maxFoci - 1;
  const list = $("extra-foci");
  list.replaceChildren();
  view.extra.forEach((f, i) => {
    const li = el("li", `${f.category}: ${f.description} · ${cellText(f.cell)} `);
    const moves = [["↑", i - 1], ["↓", i + 1]].filter(([, j]) => j >= 0 && j < view.extra.length);
    for (const [label, j] of moves) {
      const b = el("button", label);
      b.type = "button";
      b.addEventListener("click", () => { [view.extra[i], view.extra[j]] = [view.extra[j], view.extra[i]]; drawExtra(); });
      li.appendChild(b);
    }
    const remove = el("button", "×");
    remove.type = "button";
    remove.addEventListener("click", () => { view.extra.splice(i, 1); drawExtra(); });
    li.appendChild(remove);
    list.appendChild(li);
  });
}

function addExtra() {
  if (!view.item || view.extra.length >= session.maxFoci - 1) return;
  if (view.cell === null) { say("Click the patch of the further focus first.", "bad"); return; }
  const f = { cell: view.cell, category: $("category").value, description: $("description").value };
  if (view.candidateId !== null && view.candidateId !== undefined) f.candidate_id = view.candidateId;
  view.extra.push(f);
  drawExtra();
}

function show(item) {
  view.item = item;
  view.extra = (item.extra_foci || []).map((f) => ({ ...f }));
  view.candidateId = item.candidate_id;
  $("frame").src = "/images/" + encodeURIComponent(item.token);
  drawOverlay();
  drawPanel();
  if (item.status === "accepted") {
    // Highlight the chosen candidate, then show what was decided (it may differ).
    chooseCandidate(item.candidates.find((c) => c.id === item.candidate_id) || null);
    view.candidateId = item.candidate_id;
    $("category").value = item.category;
    $("description").value = item.description;
    setCell(item.cell);
  } else {
    setCell(null);
    $("description").value = "";
    chooseCandidate(item.candidates[0] || null);
  }
  document.body.dataset.itemVersion = String(item.version);
  drawExtra();
  drawHistory();
}

async function load(token, pass) {
  const r = await api("GET", `/api/items/${encodeURIComponent(token)}/${pass}`);
  if (!r.ok) { say(r.data ? r.data.error : "cannot load the item", "bad"); return false; }
  show(r.data);
  return true;
}

async function refreshProgress() {
  const r = await api("GET", "/api/queue?limit=5");
  if (r.ok) showProgress(r.data.progress);
  return r.ok ? r.data.entries : [];
}

async function next() {
  const entries = await refreshProgress();
  const it = view.item;
  const n = entries.find((e) => !(it && e.token === it.token && e.pass === it.pass));
  if (!n) { say("Nothing left in your queue.", "good"); return; }
  history.pushState(null, "", reviewUrl(n.token, n.pass));
  await load(n.token, n.pass);
}

function explain(r) {
  if (r.status === 409 && r.data && r.data.current) {
    const c = r.data.current;
    show(c);
    return `Changed meanwhile by ${c.decided_by_name || "someone"}: now ${c.status} at version ${c.version}. Review it again.`;
  }
  return r.data && r.data.error ? r.data.error : `request failed (${r.status})`;
}

async function decide(action) {
  if (view.busy || !view.item) return;
  const it = view.item;
  const body = { version: it.version, action };
  if (action === "accept") {
    if (view.cell === null) { say("Click the patch of the focus object first.", "bad"); return; }
    body.cell = view.cell;
    body.category = $("category").value;
    body.description = $("description").value;
    body.candidate_id = view.candidateId;
    body.extra_foci = view.extra;
  }
  view.busy = true;
  try {
    const r = await api("POST", `/api/items/${encodeURIComponent(it.token)}/${it.pass}/decision`, body);
    if (!r.ok) { say(explain(r), "bad"); return; }
    setUndoStack(undoStack().concat([{ token: it.token, pass: it.pass }]));
    say(action === "accept" ? `Accepted ${it.token}.` : `Rejected ${it.token}.`, "good");
    document.body.dataset.lastSaved = `${it.token}/${it.pass}/${r.data.version}`;
    await next();
  } finally {
    view.busy = false;
  }
}

async function skip() {
  if (view.busy || !view.item) return;
  const it = view.item;
  const r = await api("POST", `/api/items/${encodeURIComponent(it.token)}/${it.pass}/skip`, {});
  if (!r.ok) { say(explain(r), "bad"); return; }
  say(`Skipped ${it.token}.`);
  await next();
}

async function undo() {
  if (view.busy) return;
  const stack = undoStack();
  const last = stack.pop();
  if (!last) { say("Nothing of yours to undo on this page.", "bad"); return; }
  view.busy = true;
  try {
    if (!view.item || view.item.token !== last.token || view.item.pass !== last.pass) {
      history.pushState(null, "", reviewUrl(last.token, last.pass));
      if (!(await load(last.token, last.pass))) return;
    }
    const it = view.item;
    const r = await api("POST", `/api/items/${encodeURIComponent(it.token)}/${it.pass}/undo`, { version: it.version });
    if (!r.ok) { say(explain(r), "bad"); return; }
    setUndoStack(stack);
    show(r.data);
    say(`Undone: ${it.token} is ${r.data.status} again.`, "good");
    refreshProgress();
  } finally {
    view.busy = false;
  }
}

function moveCell(dr, dc) {
  const it = view.item;
  const cell = view.cell === null ? Math.floor(it.grid_rows / 2) * it.grid_cols + Math.floor(it.grid_cols / 2) : view.cell;
  const row = Math.min(it.grid_rows - 1, Math.max(0, Math.floor(cell / it.grid_cols) + dr));
  const col = Math.min(it.grid_cols - 1, Math.max(0, (cell % it.grid_cols) + dc));
  setCell(row * it.grid_cols + col);
}

function cycleCategory(step) {
  const select = $("category");
  const n = CATEGORIES.length;
  select.selectedIndex = (select.selectedIndex + step + n) % n;
}

function onKey(e) {
  const typing = e.target.tagName === "INPUT" || e.target.tagName === "SELECT";
  if (typing) {
    if (e.key === "Enter") { e.preventDefault(); decide("accept"); }
    else if (e.key === "Escape") { e.target.blur(); }
    return;
  }
  if (e.ctrlKey && e.key.toLowerCase() === "z") { e.preventDefault(); undo(); return; }
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  const arrows = { ArrowUp: [-1, 0], ArrowDown: [1, 0], ArrowLeft: [0, -1], ArrowRight: [0, 1] };
  if (arrows[e.key]) { e.preventDefault(); moveCell(...arrows[e.key]); return; }
  if (/^[1-9]$/.test(e.key)) {
    const c = view.item && view.item.candidates[Number(e.key) - 1];
    if (c) chooseCandidate(c);
    return;
  }
  const actions = {
    a: () => decide("accept"), Enter: () => decide("accept"), r: () => decide("reject"),
    s: () => skip(), u: () => undo(), f: () => addExtra(), n: () => next(), c: () => cycleCategory(1), C: () => cycleCategory(-1),
    e: () => $("description").focus(), "?": () => { $("help").hidden = !$("help").hidden; },
  };
  if (actions[e.key]) { e.preventDefault(); actions[e.key](); }
}

(async function main() {
  for (const [value, label] of CATEGORIES) {
    const option = el("option", label);
    option.value = value;
    $("category").appendChild(option);
  }
  await requireSession();
  const overlay = $("overlay");
  overlay.addEventListener("click", (e) => { const c = cellAt(e); if (c !== null) setCell(c); });
  overlay.addEventListener("mousemove", (e) => placeCell($("hover-cell"), cellAt(e)));
  overlay.addEventListener("mouseleave", () => placeCell($("hover-cell"), null));
  $("accept").addEventListener("click", () => decide("accept"));
  $("reject").addEventListener("click", () => decide("reject"));
  $("skip").addEventListener("click", () => skip());
  $("undo").addEventListener("click", () => undo());
  $("add-extra").addEventListener("click", () => addExtra());
  $("help-toggle").addEventListener("click", (e) => { e.preventDefault(); $("help").hidden = !$("help").hidden; });
  document.addEventListener("keydown", onKey);
  window.addEventListener("popstate", () => {
    const q = new URLSearchParams(location.search);
    if (q.get("token")) load(q.get("token"), q.get("pass") || "1");
  });
  const q = new URLSearchParams(location.search);
  if (q.get("token")) {
    await load(q.get("token"), q.get("pass") || "1");
    await refreshProgress();
  } else {
    await next();
  }
  document.body.dataset.ready = "1";
})();

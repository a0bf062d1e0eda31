// quadflight dashboard: plan, fly and watch a simulated Crazyflie, and browse past flights.
//
// Talks only to the service's own API (same origin). Incoming telemetry is appended to
// typed-array tracks as it arrives; drawing happens at most once per animation frame.

import {
  Track,
  Box,
  COLORS,
  ISO_DEFAULT,
  drawPath,
  drawTime,
  drawIso,
  drawAttitude,
  drawCompare,
  drawError,
  drawScatter,
  addWorld,
  OUTCOME_COLORS,
  OUTCOME_OTHER,
} from './plots.js';

const $ = (id) => document.getElementById(id);
const DEG = 180 / Math.PI;
const ROTOR_MAX_DEFAULT = 2500; // Crazyflie, rad/s
const HOVER_RAD_S = 1790; // about, for the Crazyflie
const DEFAULT_SETTLE_S = 2;

// ---------------------------------------------------------------- test/diagnostic hook
const probe = {
  framesReceived: 0,
  framesDrawn: 0,
  draws: 0,
  lagged: 0,
  flightId: null,
  status: null,
  mode: null,
  done: false,
  planId: null,
  online: true,
  healthChecks: 0,
};
window.__quadflight = probe;

// ---------------------------------------------------------------- examples
const fmtN = (v) => String(Math.round(v * 1000) / 1000);

function rowsText(rows) {
  return rows.map((r) => r.map(fmtN).join(' ')).join('\n');
}

function gridLines() {
  // equally spaced samples along straight lines (0.5 m apart); the planner's clean-up
  // removes the interior ones of each line
  const corners = [
    [0, 0, 0.5],
    [2, 0, 0.5],
    [2, 2, 0.5],
    [2, 2, 1.5],
    [0, 2, 1.5],
  ];
  const out = [corners[0]];
  for (let i = 1; i < corners.length; i++) {
    const a = corners[i - 1];
    const b = corners[i];
    const len = Math.hypot(b[0] - a[0], b[1] - a[1], b[2] - a[2]);
    const n = Math.round(len / 0.5);
    for (let j = 1; j <= n; j++) out.push(a.map((v, k) => v + ((b[k] - v) * j) / n));
  }
  return out;
}

function helix() {
  const out = [];
  for (let i = 0; i <= 16; i++) {
    const a = (i * Math.PI) / 4;
    out.push([Math.cos(a) - 1, Math.sin(a), 0.5 + i * 0.1]);
  }
  return out;
}

function figureEight() {
  const out = [];
  for (let i = 0; i <= 8; i++) {
    const a = (i * Math.PI) / 4;
    out.push([1.5 * Math.sin(a), 0.8 * Math.sin(2 * a), 1]);
  }
  return out;
}

const EXAMPLES = [
  {
    id: 'square',
    name: 'Square climb (seed Fig. 4)',
    rows: [
      [0, 0, 0],
      [2, 0, 0],
      [2, 2, 0],
      [2, 2, 2],
      [0, 2, 2],
      [0, 0, 2],
    ],
  },
  { id: 'grid', name: 'Grid samples along lines', rows: gridLines() },
  { id: 'helix', name: 'Loopy path (helix, two turns)', rows: helix() },
  { id: 'eight', name: 'Figure eight', rows: figureEight() },
  {
    id: 'hop',
    name: 'Short hop (quick test)',
    rows: [
      [0, 0, 0],
      [0.6, 0, 0.3],
    ],
  },
  {
    id: 'yaw',
    name: 'Turn with yaw (x y z yaw rows)',
    rows: [
      [0, 0, 1, 0],
      [1, 0, 1, 1.5708],
      [1, 1, 1, 3.1416],
    ],
  },
];

// The project's example worlds (examples/worlds/*.json), embedded: the page cannot read the repo.
const WORLD_EXAMPLES = [
  { id: 'maze', name: 'Maze (4 walls, start and goal)', world: {"bounds":{"extents":[0,10,0,6,0,3]},"blocks":[{"extents":[2,2.3,0,4.2,0,3],"color":[0.55,0.55,0.6]},{"extents":[4.5,4.8,1.8,6,0,3],"color":[0.55,0.55,0.6]},{"extents":[7,7.3,0,4.2,0,3],"color":[0.55,0.55,0.6]},{"extents":[7.3,9.2,2.5,2.8,0,3],"color":[0.55,0.55,0.6]}],"start":[0.7,0.7,1.2],"goal":[9.3,0.7,1.2],"resolution":[0.1,0.1,0.1],"margin":0.25} },
  { id: 'forest', name: 'Forest (24 trees)', world: {"bounds":{"extents":[0,8,0,8,0,3]},"blocks":[{"extents":[1.125,1.425,2.236,2.536,0,3],"color":[0.35,0.6,0.3]},{"extents":[1.068,1.368,3.783,4.083,0,3],"color":[0.35,0.6,0.3]},{"extents":[0.829,1.129,5.254,5.554,0,3],"color":[0.35,0.6,0.3]},{"extents":[0.819,1.119,6.617,6.917,0,3],"color":[0.35,0.6,0.3]},{"extents":[2.235,2.535,0.845,1.145,0,3],"color":[0.35,0.6,0.3]},{"extents":[2.412,2.712,2.613,2.913,0,3],"color":[0.35,0.6,0.3]},{"extents":[2.262,2.562,3.712,4.012,0,3],"color":[0.35,0.6,0.3]},{"extents":[2.514,2.814,5.474,5.774,0,3],"color":[0.35,0.6,0.3]},{"extents":[2.489,2.789,6.598,6.898,0,3],"color":[0.35,0.6,0.3]},{"extents":[4.088,4.388,0.823,1.123,0,3],"color":[0.35,0.6,0.3]},{"extents":[4.029,4.329,2.345,2.645,0,3],"color":[0.35,0.6,0.3]},{"extents":[3.672,3.972,3.659,3.959,0,3],"color":[0.35,0.6,0.3]},{"extents":[3.754,4.054,5.408,5.708,0,3],"color":[0.35,0.6,0.3]},{"extents":[3.69,3.99,6.691,6.991,0,3],"color":[0.35,0.6,0.3]},{"extents":[5.319,5.619,0.986,1.286,0,3],"color":[0.35,0.6,0.3]},{"extents":[5.274,5.574,2.231,2.531,0,3],"color":[0.35,0.6,0.3]},{"extents":[5.03,5.33,3.703,4.003,0,3],"color":[0.35,0.6,0.3]},{"extents":[5.34,5.64,5.214,5.514,0,3],"color":[0.35,0.6,0.3]},{"extents":[5.157,5.457,6.693,6.993,0,3],"color":[0.35,0.6,0.3]},{"extents":[6.627,6.927,0.95,1.25,0,3],"color":[0.35,0.6,0.3]},{"extents":[6.797,7.097,2.549,2.849,0,3],"color":[0.35,0.6,0.3]},{"extents":[6.522,6.822,3.887,4.187,0,3],"color":[0.35,0.6,0.3]},{"extents":[6.663,6.963,5.438,5.738,0,3],"color":[0.35,0.6,0.3]},{"extents":[6.765,7.065,6.544,6.844,0,3],"color":[0.35,0.6,0.3]}],"start":[0.5,0.5,1.0],"goal":[7.5,7.5,1.5],"resolution":0.1,"margin":0.25} },
  { id: 'window', name: 'Window in a wall', world: {"bounds":{"extents":[0,6,0,4,0,3]},"blocks":[{"extents":[2.9,3.1,0,1.4,0,3],"color":[0.7,0.5,0.3]},{"extents":[2.9,3.1,2.6,4,0,3],"color":[0.7,0.5,0.3]},{"extents":[2.9,3.1,1.4,2.6,0,0.9],"color":[0.7,0.5,0.3]},{"extents":[2.9,3.1,1.4,2.6,2.1,3],"color":[0.7,0.5,0.3]}],"start":[0.8,0.6,2.4],"goal":[5.2,0.6,0.6],"resolution":0.1,"margin":0.2} },
  { id: 'ceiling', name: 'Low ceiling', world: {"bounds":{"extents":[-0.5,4.5,-0.5,4.5,0,1.6]},"blocks":[{"extents":[-0.5,4.5,-0.5,4.5,1.2,1.6],"color":[0.6,0.6,0.8]}],"start":[0,0,0.4],"goal":[4,4,0.8],"resolution":0.1,"margin":0.3} },
];

// ---------------------------------------------------------------- state
const state = {
  online: true,
  plan: null, // PlanResource
  planKey: null, // JSON of the plan document it answered
  planTracks: null, // {pos, vel, acc}
  markers: [], // [{p, kind}]
  flight: null,
  view: { ...ISO_DEFAULT },
  cursorT: null, // scrubbed time on a finished flight
  history: [],
  nextCursor: null,
  selected: new Set(),
  compare: null, // {items:[{label,color,actual,desired,flight}]}
  busy: false,
  planStale: false,
  rotorMax: ROTOR_MAX_DEFAULT,
  rotorMin: 0,
  planWorld: null, // the world document the plan on show was made in, or null
};

// ---------------------------------------------------------------- formatting
function fmt(v, digits = 2) {
  return typeof v === 'number' && Number.isFinite(v) ? v.toFixed(digits) : '—';
}

/** A distance error: mm below 1 cm, cm below 1 m, metres from 1 m on. */
function fmtErr(m) {
  if (typeof m !== 'number' || !Number.isFinite(m)) return '—';
  const a = Math.abs(m);
  if (a >= 1) return `${m.toFixed(2)} m`;
  if (a >= 0.01) return `${(m * 100).toFixed(1)} cm`;
  return `${(m * 1000).toFixed(1)} mm`;
}

function errorNorm(p, d) {
  if (!p || !d) return NaN;
  return Math.hypot(p[0] - d[0], p[1] - d[1], p[2] - d[2]);
}

function fmtTime(iso) {
  if (!iso) return '—';
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  const same = d.toDateString() === new Date().toDateString();
  const time = d.toLocaleTimeString([], { hour: '2-digit', minute: '2-digit', second: '2-digit' });
  return same ? time : `${d.toLocaleDateString()} ${time}`;
}

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v == null || v === false) continue;
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k === 'style') e.style.cssText = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children.flat()) {
    if (c == null) continue;
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

// UUID v7 ids begin with their creation time, so flights made minutes apart share their
// first digits; the last ones are random and tell them apart.
function shortId(id) {
  const s = String(id ?? '');
  const hex = s.replace(/-/g, '');
  return hex.length > 8 ? `…${hex.slice(-8)}` : s;
}

function idCode(id, cls = 'id') {
  return el('code', { class: cls, title: id, text: shortId(id) });
}

/** The optional name of a flight (resource or document), trimmed, or null. */
function nameOf(f) {
  const n = f && (f.name ?? (f.request && f.request.name));
  return typeof n === 'string' && n.trim() ? n.trim() : null;
}

function tagsOf(f) {
  const t = f && (f.tags ?? (f.request && f.request.tags));
  return Array.isArray(t) ? t.filter((x) => typeof x === 'string' && x.trim()).map((x) => x.trim()) : [];
}

/** A flight's name if it has one, else its short id. */
function flightLabel(id, name) {
  return name || shortId(id);
}

/** Where a flight's telemetry came from: `simulated` (flown here) or `recorded` (imported
 * from a real vehicle's log). A server from before recordings sends no source. */
function sourceOf(f) {
  return f && f.source === 'recorded' ? 'recorded' : 'simulated';
}

/** The small "recorded" badge of an imported flight, or null for a simulated one. */
function sourceBadge(source) {
  if (source !== 'recorded') return null;
  return el('span', { class: 'badge src-recorded', title: "Recorded: imported from a real vehicle's log, not simulated", text: 'recorded' });
}

// ---------------------------------------------------------------- API access
class Offline extends Error {}

// The optional API token: asked for once when the service answers 401, kept for the tab.
const TOKEN_KEY = 'quadflight.token';
function apiToken() {
  try { return sessionStorage.getItem(TOKEN_KEY) || ''; } catch { return ''; }
}
function askToken() {
  const t = window.prompt('This quadflight service needs an API token:', '');
  if (t === null || t.trim() === '') return false;
  try { sessionStorage.setItem(TOKEN_KEY, t.trim()); } catch { /* private mode: ask again next time */ }
  return true;
}

async function api(path, { method = 'GET', body } = {}, retried = false) {
  let resp;
  const headers = body !== undefined ? { 'Content-Type': 'application/json', Accept: 'application/json' } : { Accept: 'application/json' };
  const token = apiToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  try {
    resp = await fetch(path, {
      method,
      headers,
      body: body !== undefined ? JSON.stringify(body) : undefined,
      cache: 'no-store',
    });
  } catch {
    goOffline();
    throw new Offline('The server is unreachable.');
  }
  if (resp.status === 401 && !retried && askToken()) return api(path, { method, body }, true);
  let data = null;
  const ct = resp.headers.get('content-type') || '';
  if (ct.includes('json')) data = await resp.json().catch(() => null);
  return { ok: resp.ok, status: resp.status, data, retryAfter: resp.headers.get('retry-after') };
}

function apiError(res) {
  const e = res.data && res.data.error;
  if (e) return { code: e.code, message: e.message, field: e.field || null, status: res.status, retryAfter: res.retryAfter };
  return { code: 'http_' + res.status, message: `The server answered ${res.status}.`, field: null, status: res.status };
}

// ---------------------------------------------------------------- server features
// What this server's flight document accepts, from its OpenAPI document: an older server
// rejects fields it does not know, so the form offers only those it lists.
const features = { name: false };

async function detectFeatures() {
  let res;
  try {
    res = await api('/openapi.json');
  } catch {
    return;
  }
  const props = res.ok && res.data && res.data.components && res.data.components.schemas && res.data.components.schemas.FlightDocument && res.data.components.schemas.FlightDocument.properties;
  const name = props && props.name;
  features.name = !!name;
  probe.features = { ...features };
  $('name-field').hidden = !features.name;
  const max = name && Number(name.maxLength);
  if (max > 0) $('flight_name').maxLength = max;
}

// ---------------------------------------------------------------- connection banner
let healthDelay = 1000;
let healthTimer = null;
let healthCountdown = null;
let healthChecking = false;
let heartbeat = null;

function setConn(kind, text) {
  $('conn').dataset.state = kind;
  $('conn-text').textContent = text;
}

function goOffline() {
  if (!state.online) return;
  state.online = false;
  probe.online = false;
  setConn('offline', 'Disconnected');
  $('banner').hidden = false;
  healthDelay = 1000;
  scheduleHealth();
  waitForServer(state.flight);
}

/** A flight being followed when the server went away: say what the page waits for. */
function waitForServer(fl) {
  if (!fl || fl.done) return;
  fl.note = 'connection lost, waiting for the server';
  statusDirty = true;
  scheduleDraw();
}

// A timer id is a plain number: the pending check and its countdown are kept side by side.
function stopHealthTimers() {
  clearTimeout(healthTimer);
  clearInterval(healthCountdown);
  healthTimer = null;
  healthCountdown = null;
}

function scheduleHealth() {
  stopHealthTimers();
  let left = Math.round(healthDelay / 1000);
  const tick = () => {
    $('banner-text').textContent = `The server is unreachable. Reconnecting in ${left} s…`;
  };
  tick();
  healthCountdown = setInterval(() => {
    left = Math.max(0, left - 1);
    tick();
  }, 1000);
  healthTimer = setTimeout(() => {
    stopHealthTimers();
    checkHealth();
  }, healthDelay);
}

async function checkHealth() {
  if (healthChecking) return; // "Retry now" during a check: the check under way answers
  healthChecking = true;
  probe.healthChecks += 1;
  $('banner-text').textContent = 'The server is unreachable. Trying to reconnect…';
  let up = false;
  try {
    const r = await fetch('/healthz', { cache: 'no-store' });
    up = r.ok;
  } catch {
    /* still down */
  } finally {
    healthChecking = false;
  }
  if (up) {
    goOnline();
    return;
  }
  if (state.online) return; // came back by another path meanwhile
  healthDelay = Math.min(healthDelay * 2, 30000) * (0.85 + Math.random() * 0.3);
  scheduleHealth();
}

function goOnline() {
  if (state.online) return;
  state.online = true;
  probe.online = true;
  stopHealthTimers();
  $('banner').hidden = true;
  setConn('online', 'Reconnected');
  setTimeout(() => state.online && setConn('online', 'Connected'), 4000);
  loadHistory();
  const fl = state.flight;
  if (fl && !fl.done && !fl.ws) openLive(fl);
  if (study.id && !study.done && !study.ws) openStudyLive(study.id);
}

function startHeartbeat() {
  clearInterval(heartbeat);
  heartbeat = setInterval(async () => {
    if (!state.online || document.hidden) return;
    try {
      const r = await fetch('/healthz', { cache: 'no-store' });
      if (!r.ok && r.status >= 500) goOffline();
    } catch {
      goOffline();
    }
  }, 10000);
}

// ---------------------------------------------------------------- editor parsing
const FIELD_CONTROLS = {
  'planner.degree': 'degree',
  'planner.continuity': 'continuity',
  'planner.k_t': 'k_t',
  'planner.time_scale': 'time_scale',
  'planner.thrust_margin': 'thrust_margin',
  'planner.remove_redundant': 'remove_redundant',
  'sim.realtime_factor': 'realtime_factor',
  name: 'flight_name',
};

/** Parse the waypoint editor. Returns {waypoints, base, lines} or {error}. */
function parseEditor(text) {
  const src = text.trim();
  if (!src) return { error: 'Enter at least two waypoints.' };
  if (src[0] === '[' || src[0] === '{') {
    let v;
    try {
      v = JSON.parse(src);
    } catch (e) {
      return { error: `This is not valid JSON: ${e.message}` };
    }
    if (Array.isArray(v)) return { waypoints: v, base: null, lines: null };
    if (v && typeof v === 'object') {
      if (!('waypoints' in v)) return { error: 'The JSON document has no "waypoints" array.' };
      return { waypoints: v.waypoints, base: v, lines: null };
    }
    return { error: 'JSON must be an array of rows or a flight document object.' };
  }
  const waypoints = [];
  const lines = [];
  const all = text.split('\n');
  for (let i = 0; i < all.length; i++) {
    const line = all[i].replace(/#.*$/, '').trim();
    if (!line) continue;
    const toks = line.split(/[\s,;]+/).filter(Boolean);
    const row = [];
    for (const tok of toks) {
      const n = Number(tok);
      if (!Number.isFinite(n)) {
        return { error: `Line ${i + 1}: “${tok}” is not a number. Each row is x y z or x y z yaw.`, line: i + 1 };
      }
      row.push(n);
    }
    waypoints.push(row);
    lines.push(i + 1);
  }
  return { waypoints, base: null, lines };
}

/** Parse the map-file box. Returns {world} (null when empty) or {error}. */
function parseWorld(text) {
  const src = text.trim();
  if (!src) return { world: null };
  let v;
  try {
    v = JSON.parse(src);
  } catch (e) {
    return { error: `The map file is not valid JSON: ${e.message}` };
  }
  if (!v || typeof v !== 'object' || Array.isArray(v)) return { error: 'A map file is a JSON object with "bounds" and "blocks" (and optionally "start", "goal", "margin").' };
  // a flight document with a world inside: its world
  if (v.world && typeof v.world === 'object' && !('bounds' in v) && !('blocks' in v)) v = v.world;
  return { world: v };
}

const hasStartGoal = (w) => !!w && Array.isArray(w.start) && Array.isArray(w.goal);

/** What the views draw of a world document: extents, colours, start, goal, margin. */
function worldView(w) {
  if (!w || typeof w !== 'object') return null;
  const bounds = w.bounds && Array.isArray(w.bounds.extents) ? w.bounds.extents : Array.isArray(w.bounds) ? w.bounds : null;
  const blocks = (Array.isArray(w.blocks) ? w.blocks : []).filter((b) => b && Array.isArray(b.extents)).map((b) => ({ extents: b.extents.map(Number), color: Array.isArray(b.color) ? b.color.map(Number) : null }));
  const pt = (p) => (Array.isArray(p) && p.length >= 3 && p.slice(0, 3).every((v) => Number.isFinite(Number(v))) ? p.slice(0, 3).map(Number) : null);
  return { bounds: bounds && bounds.map(Number), blocks, start: pt(w.start), goal: pt(w.goal), margin: Number(w.margin) > 0 ? Number(w.margin) : 0 };
}

function worldSummaryText(w) {
  const v = worldView(w);
  if (!v) return 'No world: the flight is free of obstacles.';
  const parts = [`${v.blocks.length} block${v.blocks.length === 1 ? '' : 's'}`];
  const b = v.bounds;
  if (b && b.length === 6) parts.push(`bounds ${fmtN(b[1] - b[0])} × ${fmtN(b[3] - b[2])} × ${fmtN(b[5] - b[4])} m`);
  if (v.start && v.goal) parts.push(`start (${v.start.map(fmtN).join(', ')}) → goal (${v.goal.map(fmtN).join(', ')})`);
  else parts.push('no start and goal: give waypoints');
  if (v.margin) parts.push(`margin ${fmtN(v.margin)} m`);
  return parts.join(' · ');
}

function numberControl(id, { optional = false } = {}) {
  const input = $(id);
  if (input.validity && input.validity.badInput) return { error: 'Enter a number.' };
  const raw = input.value.trim();
  if (raw === '') return optional ? { value: undefined } : { error: 'Enter a number.' };
  const n = Number(raw);
  if (!Number.isFinite(n)) return { error: 'Enter a number.' };
  return { value: n };
}

/** Read the whole form into a plan document and a flight document. */
function readForm() {
  const parsed = parseEditor($('waypoints').value);
  const errors = [];
  const base = parsed.base || {};
  const wres = parseWorld($('world').value);
  if (wres.error) errors.push({ field: 'world', message: wres.error, local: true });
  // the map-file box wins over a world inside a pasted flight document
  const world = wres.world || (base.world && typeof base.world === 'object' ? base.world : null);
  const editorEmpty = !$('waypoints').value.trim();
  // with a start and a goal, no waypoints (or the toggle) means: search the route
  const route = hasStartGoal(world) && ($('world-route').checked || editorEmpty);
  if (parsed.error && !route) errors.push({ field: 'waypoints', message: parsed.error, local: true });
  const planner = { ...(base.planner || {}) };
  const sim = { ...(base.sim || {}) };
  const take = (id, target, key, opts) => {
    const r = numberControl(id, opts);
    if (r.error) errors.push({ field: Object.keys(FIELD_CONTROLS).find((f) => FIELD_CONTROLS[f] === id), message: r.error, local: true });
    else if (r.value === undefined) delete target[key];
    else target[key] = r.value;
  };
  take('degree', planner, 'degree');
  planner.continuity = $('continuity').value;
  take('k_t', planner, 'k_t');
  take('time_scale', planner, 'time_scale');
  take('thrust_margin', planner, 'thrust_margin', { optional: true });
  planner.remove_redundant = $('remove_redundant').checked;
  take('realtime_factor', sim, 'realtime_factor');
  if (errors.length) return { errors };
  const planDoc = route ? { planner } : { waypoints: parsed.waypoints, planner };
  if (base.vehicle != null) planDoc.vehicle = base.vehicle;
  const flightDoc = { ...base, waypoints: parsed.waypoints, planner, sim };
  if (route) delete flightDoc.waypoints;
  if (world) {
    planDoc.world = world;
    flightDoc.world = world;
    delete flightDoc.world_id;
  } else if (base.world_id != null) planDoc.world_id = base.world_id;
  if (base.route != null && (world || base.world_id != null)) planDoc.route = base.route;
  delete flightDoc.plan_id;
  const name = $('flight_name').value.trim();
  if (features.name && name) flightDoc.name = name;
  return { planDoc, flightDoc, lines: route ? null : parsed.lines, fromDoc: !!parsed.base, world, route, worldInBox: !!wres.world };
}

/** Copy a pasted flight document's planner/sim options into the form controls. */
function syncFormFromEditor() {
  const parsed = parseEditor($('waypoints').value);
  if (!parsed.base) return;
  const p = parsed.base.planner || {};
  const set = (id, v) => {
    if (v !== undefined && v !== null) $(id).value = String(v);
  };
  set('degree', p.degree);
  if (p.continuity === 'smooth' || p.continuity === 'stop') $('continuity').value = p.continuity;
  set('k_t', p.k_t);
  set('time_scale', p.time_scale);
  if ('thrust_margin' in p) $('thrust_margin').value = p.thrust_margin == null ? '' : String(p.thrust_margin);
  if (typeof p.remove_redundant === 'boolean') $('remove_redundant').checked = p.remove_redundant;
  const s = parsed.base.sim || {};
  set('realtime_factor', s.realtime_factor);
  if (typeof parsed.base.name === 'string') $('flight_name').value = parsed.base.name;
}

// ---------------------------------------------------------------- stale plan
// The plan on show belongs to the form as it was when Plan answered. Once the form has
// changed, or an error was shown for it, the plan is marked stale until the next Plan.
let planErrorStale = false;

function currentPlanKey() {
  const f = readForm();
  return f.errors ? null : JSON.stringify(f.planDoc);
}

function refreshStale() {
  const box = $('plan-summary');
  const shown = !!state.plan && box.dataset.ready === 'true';
  const stale = shown && (planErrorStale || currentPlanKey() !== state.planKey);
  box.dataset.stale = String(stale);
  const note = $('stale-note');
  if (note) note.hidden = !stale;
  probe.planStale = stale;
  if (stale !== state.planStale) {
    state.planStale = stale;
    scheduleDraw();
  }
}

// ---------------------------------------------------------------- field errors
function clearErrors() {
  for (const e of document.querySelectorAll('.field-error')) e.textContent = '';
  for (const e of document.querySelectorAll('[aria-invalid="true"]')) e.removeAttribute('aria-invalid');
}

const CODE_WORDS = { no_route: 'No route', unsafe_trajectory: 'Unsafe trajectory' };

/** A server error field that belongs to the world: its document, start, goal or route. */
function isWorldField(field) {
  return field === 'world' || field.startsWith('world.') || field.startsWith('world[') || field === 'world_id' || field === 'start' || field === 'goal' || field === 'route' || field.startsWith('route.');
}

function showError(err, ctx = {}) {
  planErrorStale = true;
  refreshStale();
  const field = err.field || '';
  let controlId = FIELD_CONTROLS[field] || null;
  let message = err.message || 'Something went wrong.';
  const word = CODE_WORDS[err.code];
  if (word) message = `${word}: ${message}`;
  probe.lastError = { code: err.code || null, field: field || null, message: err.message || '' };
  if (!controlId && isWorldField(field) && (ctx.worldInBox || !ctx.fromDoc || err.local)) {
    controlId = 'world';
    if (!err.local) {
      // the server's message often begins with the field inside the world (blocks[1].extents: …)
      const inner = field.replace(/^world\./, '');
      if (word) message = `${word} (${field}): ${err.message}`;
      else if (inner !== field && message.startsWith(inner)) message = `world.${message}`;
      else message = `${field}: ${message}`;
    }
  }
  if (!controlId && field.startsWith('waypoints')) {
    controlId = 'waypoints';
    const m = /^waypoints\[(\d+)\]/.exec(field);
    if (m) {
      const i = Number(m[1]);
      const where = ctx.lines && ctx.lines[i] ? `Line ${ctx.lines[i]} (waypoint ${i})` : `Waypoint ${i}`;
      message = `${where}: ${message}`;
    }
  }
  if (!controlId && ctx.fromDoc && (field || err.status === 422)) {
    // a pasted document's other fields (vehicle.*, controller.*, sim.*, planner.segment_times…)
    controlId = 'waypoints';
    if (field) message = `${field}: ${message}`;
  }
  if (!controlId) {
    let text = message;
    if (field) text = `${field}: ${text}`;
    if (err.retryAfter) text += ` Try again in ${err.retryAfter} s.`;
    $('err-general').textContent = text;
    return;
  }
  const target = $('err-' + controlId);
  target.textContent = message;
  $(controlId).setAttribute('aria-invalid', 'true');
  if (ctx.focus !== false) $(controlId).focus({ preventScroll: false });
}

/** On a phone the results are below the form: bring them into view. */
function revealOnNarrow(target) {
  if (!window.matchMedia('(max-width: 820px)').matches) return;
  const r = target.getBoundingClientRect();
  if (r.top < 0 || r.top > window.innerHeight * 0.6) target.scrollIntoView({ behavior: 'smooth', block: 'start' });
}

function setBusy(b) {
  state.busy = b;
  $('plan-btn').disabled = b;
  $('fly-btn').disabled = b;
  $('setup').setAttribute('aria-busy', b ? 'true' : 'false');
}

// ---------------------------------------------------------------- planning
async function requestPlan(form) {
  const res = await api('/v1/plans', { method: 'POST', body: form.planDoc });
  if (!res.ok) {
    showError(apiError(res), form);
    return null;
  }
  const plan = res.data;
  const rate = Math.min(100, Math.max(1, 3000 / Math.max(plan.duration_s, 0.01)));
  const sres = await api(`/v1/plans/${encodeURIComponent(plan.id)}/samples?rate_hz=${rate.toFixed(3)}`);
  if (!sres.ok) {
    showError(apiError(sres), form);
    return null;
  }
  const s = sres.data;
  state.plan = plan;
  state.planKey = JSON.stringify(form.planDoc);
  state.planTracks = {
    pos: Track.fromArrays(s.t, s.position),
    vel: Track.fromArrays(s.t, s.velocity),
    acc: Track.fromArrays(s.t, s.acceleration),
  };
  // markers: kept filled, removed hollow; a searched route has no input waypoints (its
  // own are drawn as dots with it)
  const input = form.planDoc.waypoints || [];
  const removed = new Set((plan.removed || []).map((r) => r.index));
  state.markers = input
    .map((row, i) => ({ p: row.slice(0, 3).map(Number), kind: removed.has(i) ? 'removed' : 'kept' }))
    .filter((m) => m.p.length === 3 && m.p.every(Number.isFinite));
  state.planWorld = form.world || null;
  const vehicle = form.planDoc.vehicle || {};
  state.rotorMax = Number(vehicle.rotor_speed_max) > 0 ? Number(vehicle.rotor_speed_max) : ROTOR_MAX_DEFAULT;
  state.rotorMin = Number(vehicle.rotor_speed_min) >= 0 ? Number(vehicle.rotor_speed_min) || 0 : 0;
  probe.planId = plan.id;
  planErrorStale = false;
  renderPlanSummary(plan, form.planDoc.waypoints ? input.length : plan.input_count ?? plan.waypoints?.length ?? 0, form);
  refreshStale();
  return plan;
}

// Read the form; show its errors next to their fields and return null if it has any.
function readValidForm() {
  clearErrors();
  const form = readForm();
  if (form.errors) {
    form.errors.forEach((e, i) => showError(e, { focus: i === 0 }));
    return null;
  }
  return form;
}

async function onPlan(ev) {
  ev?.preventDefault();
  if (state.busy) return;
  const form = readValidForm();
  if (!form) return;
  setBusy(true);
  try {
    const plan = await requestPlan(form);
    if (plan) {
      leaveFlight();
      renderFlightStatus();
      scheduleDraw();
      revealOnNarrow($('plan-card'));
    }
  } catch (e) {
    if (!(e instanceof Offline)) throw e;
    $('err-general').textContent = e.message;
  } finally {
    setBusy(false);
  }
}

function renderPlanSummary(plan, inputCount, form) {
  const box = $('plan-summary');
  box.replaceChildren(el('p', { class: 'stale-note', id: 'stale-note', hidden: true, text: 'Stale: the form changed or has an error. Press Plan to see the plan of the form as it is now.' }));
  const f = plan.feasibility || {};
  const env = plan.envelope || {};
  if (typeof plan.safe === 'boolean') box.append(clearanceLine(plan));
  if (plan.route) box.append(routeLine(plan.route));
  const stats = el(
    'dl',
    { class: 'stats' },
    stat('Waypoints kept', `${plan.kept_indices.length} of ${inputCount}`),
    stat('Segments', String(plan.segment_times.length)),
    stat('Duration', `${fmt(plan.duration_s)} s`),
    stat('Planned distance', `${fmt(plan.planned_distance_m)} m`),
    stat('Peak speed', `${fmt(f.peak_speed_mps)} m/s`),
    stat('Peak accel.', `${fmt(f.peak_acceleration_mps2)} m/s²`),
    stat('Envelope excess', `${fmt(env.excess_m, 3)} m`, env.excess_m > 0.05 ? 'warn' : null),
    stat('Time scale applied', `×${fmt(f.time_scale_applied, 3)}`),
  );
  box.append(stats);

  // thrust bar
  const ratio = Number(f.thrust_ratio) || 0;
  const margin = form.planDoc.planner.thrust_margin;
  const thrust = el(
    'div',
    { class: 'thrust', 'data-feasible': String(!!f.feasible) },
    el(
      'p',
      { class: 'thrust-label', id: 'thrust-label' },
      el('strong', { text: f.feasible ? 'Feasible' : 'Not feasible' }),
      ` — peak thrust ${fmt(f.peak_thrust_n, 3)} N of ${fmt(f.max_thrust_n, 3)} N max (${fmt(ratio * 100, 0)} %) at t = ${fmt(f.peak_thrust_time_s)} s`,
    ),
    el(
      'div',
      {
        class: 'bar',
        role: 'meter',
        'aria-labelledby': 'thrust-label',
        'aria-valuemin': '0',
        'aria-valuemax': String(f.max_thrust_n ?? 1),
        'aria-valuenow': String(f.peak_thrust_n ?? 0),
      },
      el('div', { class: 'fill', style: `width:${Math.min(100, ratio * 100).toFixed(1)}%` }),
      margin ? el('div', { class: 'margin', style: `left:${Math.min(100, margin * 100)}%`, title: `thrust margin ${margin}` }) : null,
    ),
  );
  box.append(thrust);

  // segment times as a timeline
  const total = plan.segment_times.reduce((a, b) => a + b, 0) || 1;
  const timeline = el(
    'div',
    { class: 'timeline', 'aria-hidden': 'true' },
    plan.segment_times.map((st, i) =>
      el('span', { style: `flex-grow:${st / total}`, title: `segment ${i + 1}: ${fmt(st)} s` }, st / total > 0.06 ? String(i + 1) : ''),
    ),
  );
  const segList = el(
    'p',
    { class: 'seg-list' },
    el('span', { class: 'lbl', text: 'Segment times (s): ' }),
    plan.segment_times.map((st, i) => `${i + 1}: ${fmt(st)}`).join(' · '),
  );
  box.append(el('div', { class: 'segs' }, timeline, segList));

  if (plan.removed && plan.removed.length) {
    const lines = form.lines;
    box.append(
      el(
        'p',
        { class: 'removed' },
        el('span', { class: 'lbl', text: `Removed ${plan.removed.length}: ` }),
        plan.removed
          .map((r) => {
            const where = lines && lines[r.index] ? `line ${lines[r.index]}` : `#${r.index}`;
            return `${where} (${r.reason}${r.duplicate_of != null ? ` of #${r.duplicate_of}` : ''})`;
          })
          .join(', '),
      ),
    );
  }
  box.dataset.ready = 'true';
  box.dataset.planId = plan.id;
}

/** "clearance 0.27 m (margin 0.25 m) · safe · 4 repairs", red when not safe. */
function clearanceLine(plan) {
  const parts = [`clearance ${fmt(plan.min_clearance_m)} m`];
  if (Number.isFinite(plan.margin_m)) parts[0] += ` (margin ${fmt(plan.margin_m)} m)`;
  parts.push(plan.safe ? 'safe' : 'NOT safe');
  const n = Number(plan.repairs) || 0;
  parts.push(`${n} repair${n === 1 ? '' : 's'}`);
  const us = plan.unsafe_segment;
  if (us && typeof us === 'object') {
    parts.push(`segment ${us.segment} comes within ${fmt(us.clearance_m, 3)} m of ${us.block == null ? 'the bounds' : `block ${us.block}`} at t = ${fmt(us.time_s)} s`);
  }
  return el('p', { class: 'clearance', id: 'plan-clearance', 'data-safe': String(!!plan.safe) }, el('span', { class: 'lbl', text: 'World: ' }), parts.join(' · '));
}

function routeLine(r) {
  const pts = Array.isArray(r.points) ? r.points.length : 0;
  const wps = Array.isArray(r.waypoints) ? r.waypoints.length : 0;
  const bits = [`${pts} points`, `${fmt(r.length_m)} m`];
  if (Number.isFinite(r.shortened_length_m)) bits.push(`shortened ${fmt(r.shortened_length_m)} m`);
  bits.push(`${wps} waypoints`);
  if (Number.isFinite(r.expanded)) bits.push(`${r.expanded} of ${r.voxels ?? '?'} voxels expanded`);
  return el('p', { class: 'route-info', id: 'plan-route' }, el('span', { class: 'lbl', text: 'Route searched from start to goal: ' }), bits.join(' · '));
}

function stat(label, value, cls) {
  return el('div', { class: cls || null }, el('dt', { text: label }), el('dd', { text: value }));
}

// ---------------------------------------------------------------- flying
function newFlight(id, mode, request, name = null, source = 'simulated') {
  return {
    id,
    name: name || nameOf({ request }),
    source,
    mode, // 'live' | 'replay'
    request,
    status: 'queued',
    done: false,
    report: null,
    error: null,
    frames: [],
    pos: new Track(),
    dpos: new Track(),
    vel: new Track(),
    dvel: new Track(),
    acc: new Track(),
    dacc: new Track(),
    err: new Track(),
    ...extraTracks(),
    lastT: -Infinity,
    skipped: 0,
    ws: null,
    retries: 0,
  };
}

function leaveFlight() {
  const fl = state.flight;
  if (fl && fl.ws) {
    fl.leaving = true;
    fl.ws.close();
  }
  state.flight = null;
  state.cursorT = null;
  $('report').hidden = true;
  $('cancel-btn').hidden = true;
  $('scrub').disabled = true;
  probe.flightId = null;
  probe.source = null;
  probe.status = null;
  probe.mode = null;
  probe.done = false;
  probe.framesReceived = 0;
  probe.framesDrawn = 0;
}

async function onFly() {
  if (state.busy) return;
  const form = readValidForm();
  if (!form) return;
  setBusy(true);
  try {
    if (state.planKey !== JSON.stringify(form.planDoc) || !state.plan || planErrorStale) {
      const plan = await requestPlan(form);
      if (!plan) return;
    }
    if (state.plan.safe === false) {
      const ask = `This plan is marked NOT safe: it comes within ${fmt(state.plan.min_clearance_m, 3)} m of an obstacle, less than the margin ${fmt(state.plan.margin_m)} m. Fly it anyway?`;
      if (!window.confirm(ask)) {
        $('err-general').textContent = 'Not flown: the plan is not safe. Add waypoints or lower the margin, or press Fly again and confirm.';
        return;
      }
    }
    const feas = state.plan.feasibility || {};
    if (feas.feasible === false) {
      const ask =
        `This plan is marked Not feasible: it needs a peak thrust of ${fmt(feas.peak_thrust_n, 3)} N ` +
        `of the vehicle's ${fmt(feas.max_thrust_n, 3)} N (${fmt((feas.thrust_ratio ?? NaN) * 100, 0)} %), ` +
        'so the vehicle is unlikely to follow it. Fly it anyway?';
      if (!window.confirm(ask)) {
        $('err-general').textContent = 'Not flown: the plan is not feasible. Raise the time scale or lower k_t, or press Fly again and confirm.';
        return;
      }
    }
    const res = await api('/v1/flights', { method: 'POST', body: form.flightDoc });
    if (!res.ok) {
      showError(apiError(res), form);
      return;
    }
    leaveFlight();
    follow(newFlight(res.data.id, 'live', form.flightDoc, nameOf(res.data)));
    loadHistory();
    revealOnNarrow($('flight-h'));
  } catch (e) {
    if (!(e instanceof Offline)) throw e;
    $('err-general').textContent = e.message;
  } finally {
    setBusy(false);
  }
}

function follow(fl) {
  state.flight = fl;
  state.cursorT = null;
  probe.flightId = fl.id;
  probe.source = fl.source;
  probe.mode = fl.mode;
  probe.status = fl.status;
  probe.done = false;
  probe.framesReceived = 0;
  probe.framesDrawn = 0;
  $('report').hidden = true;
  $('scrub').disabled = true;
  $('cancel-btn').hidden = fl.mode !== 'live';
  const v = (fl.request && fl.request.vehicle) || {};
  if (Number(v.rotor_speed_max) > 0) state.rotorMax = Number(v.rotor_speed_max);
  renderFlightStatus();
  openLive(fl);
  scheduleDraw();
}

function liveUrl(id) {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  const token = apiToken();
  const q = token ? `?token=${encodeURIComponent(token)}` : '';
  return `${proto}//${location.host}/v1/flights/${encodeURIComponent(id)}/live${q}`;
}

function openLive(fl) {
  if (!state.online) return; // goOnline() reopens it
  const ws = new WebSocket(liveUrl(fl.id));
  fl.ws = ws;
  // every connection starts over (status, then all frames so far, then the live ones), so
  // the first message of a new connection clears what an earlier one drew; this also
  // handles a flight restarted from t = 0 after a server restart
  fl.fresh = true;
  ws.onmessage = (ev) => {
    let msg;
    try {
      msg = JSON.parse(ev.data);
    } catch {
      return;
    }
    onLiveMessage(fl, msg);
  };
  ws.onclose = () => {
    if (fl.ws === ws) fl.ws = null;
    if (fl.leaving || fl.done || state.flight !== fl) return;
    // closed early: the server went away or restarted; check and come back
    fl.retries += 1;
    const delay = Math.min(1000 * 2 ** (fl.retries - 1), 15000);
    fl.note = `connection lost, retrying in ${Math.round(delay / 1000)} s`;
    renderFlightStatus();
    setTimeout(async () => {
      if (fl.done || state.flight !== fl || fl.ws) return;
      try {
        const r = await fetch('/healthz', { cache: 'no-store' });
        if (r.ok) openLive(fl);
        else {
          goOffline();
          waitForServer(fl);
        }
      } catch {
        goOffline();
        waitForServer(fl);
      }
    }, delay);
  };
}

function onLiveMessage(fl, msg) {
  if (state.flight !== fl) return;
  if (fl.fresh) {
    fl.fresh = false;
    if (fl.frames.length) resetData(fl);
  }
  switch (msg.type) {
    case 'frame':
      ingest(fl, msg);
      break;
    case 'status':
      fl.status = msg.status;
      probe.status = msg.status;
      fl.retries = 0;
      fl.note = null;
      statusDirty = true;
      scheduleDraw();
      break;
    case 'lagged':
      fl.skipped += Number(msg.skipped) || 0;
      probe.lagged = fl.skipped;
      statusDirty = true;
      scheduleDraw();
      break;
    case 'done': {
      const f = msg.flight || {};
      fl.done = true;
      fl.status = f.status || fl.status;
      fl.report = f.report || null;
      fl.error = f.error || null;
      probe.status = fl.status;
      probe.done = true;
      $('cancel-btn').hidden = true;
      renderReport(fl);
      enableScrub(fl);
      statusDirty = true;
      scheduleDraw();
      if (fl.mode === 'live') loadHistory();
      if (fl.ws) fl.ws.close();
      break;
    }
    default:
      break;
  }
}

function resetData(fl) {
  Object.assign(fl, {
    frames: [],
    pos: new Track(),
    dpos: new Track(),
    vel: new Track(),
    dvel: new Track(),
    acc: new Track(),
    dacc: new Track(),
    err: new Track(),
    ...extraTracks(),
    lastT: -Infinity,
  });
}

// The flaws of issue 20: s(t) (controller.time_scaling), the battery (vehicle.battery) and
// the wind (sim.wind). Frames carry these fields only when the flight has them on.
function extraTracks() {
  return { scale: new Track(256), batt: new Track(256), wind: new Track(256) };
}

const num = (v) => typeof v === 'number' && Number.isFinite(v);

function ingest(fl, f) {
  if (!(f.t > fl.lastT)) return; // frames come in time order; ignore any repeat
  fl.lastT = f.t;
  fl.frames.push(f);
  const d = f.desired || {};
  fl.pos.push(f.t, f.position || []);
  fl.vel.push(f.t, f.velocity || []);
  fl.acc.push(f.t, f.acceleration || []);
  fl.dpos.push(f.t, d.position || []);
  fl.dvel.push(f.t, d.velocity || []);
  fl.dacc.push(f.t, d.acceleration || []);
  fl.err.push(f.t, [errorNorm(f.position, d.position)]);
  if (num(f.time_scale)) fl.scale.push(f.t, [f.time_scale]);
  if (num(f.battery_voltage_v) || num(f.battery_soc) || num(f.battery_current_a)) {
    fl.batt.push(f.t, [f.battery_voltage_v, num(f.battery_soc) ? f.battery_soc * 100 : NaN, f.battery_current_a]);
  }
  if (Array.isArray(f.wind) && f.wind.some(num)) fl.wind.push(f.t, f.wind);
  if (fl.status === 'queued') fl.status = 'running';
  probe.framesReceived = fl.frames.length;
  scheduleDraw();
}

async function onCancel() {
  const fl = state.flight;
  if (!fl || fl.done) return;
  try {
    const res = await api(`/v1/flights/${encodeURIComponent(fl.id)}/cancel`, { method: 'POST', body: {} });
    if (!res.ok && res.status !== 409) $('err-general').textContent = apiError(res).message;
  } catch {
    /* banner shows */
  }
}

function enableScrub(fl) {
  const s = $('scrub');
  if (!fl.frames.length) return;
  s.min = String(fl.frames[0].t);
  s.max = String(fl.lastT);
  s.step = '0.01';
  s.value = String(fl.lastT);
  s.disabled = false;
  $('scrub-out').textContent = `t = ${fmt(fl.lastT)} s`;
}

let statusDirty = true;

let statusKey = '';

function renderFlightStatus() {
  const fl = state.flight;
  const box = $('flight-status');
  if (!fl) {
    statusKey = '';
    box.textContent = state.plan ? 'Planned, not flown. Press Fly to fly this plan.' : 'No flight yet.';
    return;
  }
  const key = [fl.id, fl.name, fl.source, fl.status, fl.done, fl.frames.length, fl.skipped, fl.error, fl.note, fl.mode].join('|');
  if (key === statusKey) return;
  statusKey = key;
  const parts = [];
  parts.push(statusBadge(fl.status, fl.report, fl.done || (fl.mode === 'replay' && !!fl.report)));
  parts.push(' ');
  // "Live" only while frames may still come
  parts.push(fl.mode === 'replay' ? 'Replay of ' : fl.done ? 'Finished: ' : 'Live: ');
  if (fl.name) parts.push(el('strong', { class: 'fname', text: fl.name }), ' ');
  parts.push(idCode(fl.id, null));
  if (fl.source === 'recorded') parts.push(' ', sourceBadge(fl.source));
  if (fl.frames.length) parts.push(` · t = ${fmt(fl.lastT)} s · ${fl.frames.length} frames`);
  else if (fl.status === 'queued') parts.push(' · waiting for a worker…');
  if (fl.skipped) parts.push(` · ${fl.skipped} frames skipped (client fell behind)`);
  if (fl.error) parts.push(` · ${fl.error}`);
  if (fl.note) parts.push(` · ${fl.note}`);
  if (fl.mode === 'replay' && fl.request && Array.isArray(fl.request.waypoints)) {
    parts.push(' ');
    parts.push(el('button', { type: 'button', class: 'linkish', onclick: () => loadRequestIntoEditor(fl.request), text: fl.request.world ? 'Load its waypoints and world into the editor' : 'Load its waypoints into the editor' }));
  } else if (fl.mode === 'replay' && fl.request && fl.request.world) {
    parts.push(' ');
    parts.push(el('button', { type: 'button', class: 'linkish', onclick: () => loadRequestIntoEditor(fl.request), text: 'Load its world into the editor' }));
  }
  box.replaceChildren(...parts);
}

function loadRequestIntoEditor(req) {
  const doc = { ...req };
  delete doc.plan_id;
  if (doc.world && typeof doc.world === 'object') {
    setWorldText(JSON.stringify(doc.world, null, 1), '');
    $('world-route').checked = !Array.isArray(doc.waypoints);
    delete doc.world;
  }
  $('waypoints').value = JSON.stringify(doc, null, 1);
  $('example').value = '';
  syncFormFromEditor();
  $('waypoints').focus();
}

// ---------------------------------------------------------------- verdict
// The one-word answer to "did it fly the trajectory?", and the colour it is shown in:
// good (green) only for a flight the server judged `tracked`; warn (amber) for one that ran
// to its end without tracking; bad (red) for one that ended early; cancelled (grey).
// A server that does not send `tracked` gets the older rule: completed is good.
const BAD_OUTCOMES = new Set(['diverged', 'lost_control', 'collided', 'left_bounds', 'timeout']);

function outcomeText(r) {
  const detail = r.divergence || r.reason;
  const word = String(r.outcome).replace(/_/g, ' ');
  return detail ? `${word} (${String(detail).replace(/_/g, ' ')})` : word;
}

function verdictOf(status, report) {
  const r = report;
  if (status === 'queued' || status === 'running') return { kind: 'pending', text: '—' };
  if (status === 'cancelled' || (r && r.outcome === 'cancelled')) return { kind: 'cancelled', text: 'cancelled' };
  if (!r || !r.outcome) return status === 'failed' ? { kind: 'bad', text: 'failed' } : { kind: 'pending', text: '—' };
  if (BAD_OUTCOMES.has(r.outcome)) return { kind: 'bad', text: outcomeText(r) };
  if (r.outcome === 'completed') {
    if (r.tracked === true) return { kind: 'good', text: 'completed · tracked' };
    if (r.tracked === false) return { kind: 'warn', text: 'completed · not tracked' };
    return { kind: 'good', text: 'completed' };
  }
  return { kind: 'warn', text: outcomeText(r) }; // an outcome this page does not know yet
}

function statusBadge(status, report, done = true) {
  const v = done ? verdictOf(status, report) : { kind: 'pending' };
  const cls = v.kind === 'pending' ? `st-${status}` : `v-${v.kind}`;
  return el('span', { class: `badge ${cls}`, text: status });
}

// ---------------------------------------------------------------- report table
const REPORT_COLS = [
  ['Outcome', null], // the verdict, in its colour
  ['Distance (m)', (r) => fmt(r.distance_flown_m)],
  ['Planned distance (m)', (r) => fmt(r.planned_distance_m)],
  ['Time (s)', (r) => fmt(r.flight_time_s)],
  ['Velocity (m/s)', (r) => fmt(r.average_speed_mps)],
  ['RMS error (m)', (r) => fmt(r.position_rms_error_m, 3)],
  ['Max error (m)', (r) => fmt(r.position_max_error_m, 3)],
  ['Waypoint miss (m)', (r) => fmt(r.waypoint_max_miss_m, 3)],
  ['Final error (m)', (r) => fmt(r.final_position_error_m, 3)],
  ['Saturated (%)', (r) => fmt((r.saturated_fraction ?? NaN) * 100, 1)],
  ['Envelope excess (m)', (r) => fmt(r.envelope_excess_m, 3)],
  ['Max speed (m/s)', (r) => fmt(r.max_speed_mps)],
  ['Max tilt (°)', (r) => fmt(r.max_tilt_deg, 1)],
  ['Peak thrust (N)', (r) => fmt(r.peak_thrust_n, 3)],
  ['Feasible plan', (r) => (r.plan_feasible ? 'yes' : 'no')],
];

// Shown when a world was used: the server then reports contact and clearance.
const WORLD_COLS = [
  ['Collided', (r) => (r.collided ? `yes${r.collision && Number.isFinite(r.collision.time_s) ? ` at t = ${fmt(r.collision.time_s)} s${r.collision.block != null ? `, block ${r.collision.block}` : ''}` : ''}` : 'no'), (r) => (r.collided ? 'bad' : null)],
  ['Min clearance (m)', (r) => fmt(r.min_clearance_m, 3)],
  ['Stopped at goal', (r) => (r.stopped_at_goal ? 'yes' : 'no')],
];

const usedWorld = (r) => !!r && (typeof r.min_clearance_m === 'number' || r.collided === true || (r.collision != null && typeof r.collision === 'object'));

function fillReportTable(table, rows) {
  const cols = rows.some((row) => usedWorld(row.report)) ? REPORT_COLS.concat(WORLD_COLS) : REPORT_COLS;
  const head = el('thead', {}, el('tr', {}, el('th', { scope: 'col', text: 'Flight' }), cols.map(([h]) => el('th', { scope: 'col', text: h }))));
  // the flight column stays (it names the row for screen readers) but is kept narrow
  const body = el(
    'tbody',
    {},
    rows.map((row) => {
      const r = row.report;
      const label = el('th', { scope: 'row', title: row.title || null }, row.color ? el('span', { class: 'sw', style: `background:${row.color}`, 'aria-hidden': 'true' }) : null, row.label, row.source === 'recorded' ? [' ', sourceBadge(row.source)] : null);
      if (!r) return el('tr', {}, label, el('td', { colspan: String(cols.length), text: row.error || 'no report' }));
      const v = verdictOf(row.status || 'completed', r);
      return el(
        'tr',
        { 'data-outcome': r.outcome, 'data-verdict': v.kind, 'data-collided': typeof r.collided === 'boolean' ? String(r.collided) : null },
        label,
        cols.map(([h, f, cls]) => {
          if (!f) return el('td', { class: `outcome v-${v.kind}`, text: v.text });
          const bad = cls && cls(r);
          return el('td', { class: `num${bad ? ` v-${bad}` : ''}`, 'data-col': h, text: f(r) });
        }),
      );
    }),
  );
  table.replaceChildren(head, body);
}

function renderReport(fl) {
  fillReportTable($('report-table'), [{ label: flightLabel(fl.id, fl.name), title: fl.id, source: fl.source, status: fl.status, report: fl.report, error: fl.error || `flight ${fl.status}` }]);
  $('report').hidden = false;
}

// ---------------------------------------------------------------- history
async function loadHistory(append = false) {
  let res;
  try {
    const q = new URLSearchParams({ limit: '20' });
    if (append && state.nextCursor) q.set('cursor', state.nextCursor);
    res = await api(`/v1/flights?${q}`);
  } catch {
    return;
  }
  if (!res.ok) {
    $('hist-note').textContent = `Could not load the history: ${apiError(res).message}`;
    return;
  }
  const items = res.data.items || [];
  state.history = append ? state.history.concat(items) : items;
  state.nextCursor = res.data.next_cursor || null;
  renderHistory();
  // keep watching queued/running ones
  clearTimeout(loadHistory.timer);
  if (state.history.some((f) => f.status === 'queued' || f.status === 'running')) {
    loadHistory.timer = setTimeout(() => loadHistory(), 4000);
  }
}

function renderHistory() {
  const body = $('history-body');
  if (!state.history.length) {
    body.replaceChildren(el('tr', {}, el('td', { colspan: '9', class: 'muted', text: 'No flights yet. Fly one and it appears here.' })));
  } else {
    body.replaceChildren(
      ...state.history.map((f) => {
        const r = f.report || {};
        const v = verdictOf(f.status, f.report);
        const active = f.status === 'queued' || f.status === 'running';
        const when = fmtTime(f.created_at);
        const src = sourceOf(f);
        const who = `${src === 'recorded' ? 'recorded ' : ''}${nameOf(f) ? `“${nameOf(f)}” ` : ''}${shortId(f.id)} of ${when}`;
        const cb = el('input', {
          type: 'checkbox',
          'aria-label': `Select the flight ${who} for comparison`,
          checked: state.selected.has(f.id),
          disabled: active,
          onchange: (ev) => {
            if (ev.target.checked) state.selected.add(f.id);
            else state.selected.delete(f.id);
            updateCompareButton();
          },
        });
        return el(
          'tr',
          { 'data-id': f.id, 'data-verdict': v.kind, 'data-source': src, class: state.flight && state.flight.id === f.id ? 'current' : null },
          el('td', {}, cb),
          el(
            'td',
            { class: 'who' },
            el('time', { datetime: f.created_at, text: when }),
            el('br'),
            nameOf(f) ? [el('span', { class: 'fname', text: nameOf(f) }), ' '] : null,
            idCode(f.id),
            src === 'recorded' ? [' ', sourceBadge(src)] : null,
            tagsOf(f).length ? el('span', { class: 'tags' }, tagsOf(f).map((t) => el('span', { class: 'tag', text: t }))) : null,
          ),
          el('td', {}, statusBadge(f.status, f.report)),
          el('td', { class: `outcome v-${v.kind}`, 'data-verdict': v.kind, title: f.error || null, text: v.text }),
          el('td', { class: 'num', text: fmt(r.distance_flown_m) }),
          el('td', { class: 'num', text: fmt(r.flight_time_s) }),
          el('td', { class: 'num', text: fmt(r.average_speed_mps) }),
          el('td', { class: 'num', text: fmt(r.position_rms_error_m, 3) }),
          el('td', {}, el('button', { type: 'button', class: 'small secondary open-btn', onclick: () => openFlight(f.id), text: active ? 'Watch' : 'Replay', 'aria-label': `${active ? 'Watch' : 'Replay'} the flight ${who}` })),
        );
      }),
    );
  }
  for (const id of [...state.selected]) if (!state.history.some((f) => f.id === id)) state.selected.delete(id);
  $('more-btn').hidden = !state.nextCursor;
  updateCompareButton();
}

function updateCompareButton() {
  const n = state.selected.size;
  $('compare-btn').disabled = n !== 2;
  $('hist-note').textContent = n === 2 ? 'Two flights selected: press Compare selected.' : n > 2 ? `${n} selected: tick exactly two to compare.` : 'Newest first. Tick two flights to compare them.';
}

/** Show a stored flight: replay a finished one, follow a queued or running one live (or,
 * with `live`, one just started, however quickly it ends). */
async function openFlight(id, { live = false } = {}) {
  let res;
  try {
    res = await api(`/v1/flights/${encodeURIComponent(id)}`);
  } catch {
    return;
  }
  if (!res.ok) {
    $('hist-note').textContent = apiError(res).message;
    return;
  }
  const f = res.data;
  leaveFlight();
  const req = f.request || {};
  state.plan = null;
  state.planKey = null;
  state.planTracks = null;
  state.planWorld = null;
  state.markers = (Array.isArray(req.waypoints) ? req.waypoints : [])
    .map((row) => ({ p: row.slice(0, 3).map(Number), kind: 'kept' }))
    .filter((m) => m.p.every(Number.isFinite));
  const v = req.vehicle || {};
  state.rotorMax = Number(v.rotor_speed_max) > 0 ? Number(v.rotor_speed_max) : ROTOR_MAX_DEFAULT;
  const summary = $('plan-summary');
  summary.dataset.ready = 'false';
  summary.replaceChildren(
    sourceOf(f) === 'recorded'
      ? el('p', { class: 'muted' }, `Showing recorded flight `, nameOf(f) ? [el('strong', { text: nameOf(f) }), ' '] : null, idCode(id, null), ' ', sourceBadge('recorded'), ` (${f.status}): a real vehicle's log, imported against its plan. The plan's desired trajectory is drawn in blue and the logged positions in red; the waypoints of the plan are marked. Press Plan to plan the editor's path instead.`)
      : el('p', { class: 'muted' }, `Showing stored flight `, nameOf(f) ? [el('strong', { text: nameOf(f) }), ' '] : null, idCode(id, null), ` (${f.status}). Its desired trajectory is drawn in blue; the waypoints it was given are marked. Press Plan to plan the editor's path instead.`),
  );
  refreshStale();
  const active = live || f.status === 'queued' || f.status === 'running';
  const fl = newFlight(id, active ? 'live' : 'replay', req, nameOf(f), sourceOf(f));
  fl.report = f.report || null; // coloured by its verdict while the replay loads
  if (!active) fl.status = f.status;
  follow(fl);
  renderHistory();
  $('panels').focus({ preventScroll: true });
  $('panels').scrollIntoView({ behavior: 'smooth', block: 'start' });
}

async function onCompare() {
  const ids = [...state.selected];
  if (ids.length !== 2) return;
  const box = $('compare');
  box.hidden = false;
  const colors = [COLORS.a, COLORS.b];
  const items = [];
  for (let i = 0; i < 2; i++) {
    const meta = state.history.find((f) => f.id === ids[i]) || { id: ids[i] };
    let res;
    try {
      res = await api(`/v1/flights/${encodeURIComponent(ids[i])}/telemetry`);
    } catch {
      return;
    }
    const actual = new Track();
    const desired = new Track();
    const err = new Track();
    if (res.ok) {
      for (const fr of res.data.frames || []) {
        const d = (fr.desired && fr.desired.position) || [];
        actual.push(fr.t, fr.position);
        desired.push(fr.t, d);
        err.push(fr.t, [errorNorm(fr.position, d)]);
      }
    }
    const cap = $(`cmp-id-${'ab'[i]}`);
    cap.textContent = shortId(ids[i]);
    cap.title = ids[i];
    $(`cmp-name-${'ab'[i]}`).textContent = nameOf(meta) || '';
    $(`cmp-src-${'ab'[i]}`).replaceChildren(...[sourceBadge(sourceOf(meta))].filter(Boolean));
    items.push({ label: `${'AB'[i]} ${flightLabel(ids[i], nameOf(meta))}`, title: ids[i], source: sourceOf(meta), color: colors[i], report: meta.report, status: meta.status, error: meta.error || meta.status, actual, desired, err });
  }
  state.compare = { items };
  probe.compare = items.map((it) => ({ id: it.title, source: it.source, frames: it.actual.n }));
  fillReportTable($('compare-table'), items);
  box.dataset.ready = 'true';
  scheduleDraw();
  box.scrollIntoView({ behavior: 'smooth', block: 'nearest' });
}

// ---------------------------------------------------------------- importing a recording
/**
 * The plan a recording is imported against: the flight on show (its plan, by `flight_id`),
 * else the plan on show (`plan_id`), else none.
 */
function importTarget() {
  const fl = state.flight;
  if (fl) return { key: 'flight_id', id: fl.id, text: `the plan of flight ${flightLabel(fl.id, fl.name)}` };
  if (state.plan && state.plan.id && !state.planStale) return { key: 'plan_id', id: state.plan.id, text: `the plan ${shortId(state.plan.id)}` };
  return null;
}

function updateImportHint() {
  const t = importTarget();
  $('import-label').title = t ? `Import a real vehicle's log (CSV with a header row, or JSON columns) flown against ${t.text}` : 'Show a flight or a plan first: a recording is imported against its plan';
}

/** POST a log file to /v1/recordings against the plan on show; open the flight it makes. */
async function onImportFile(ev) {
  const file = ev.target.files && ev.target.files[0];
  ev.target.value = '';
  if (!file) return;
  const strip = $('err-general');
  strip.textContent = '';
  const target = importTarget();
  if (!target) {
    strip.textContent = 'Import recording: show a flight (Replay one from the history) or Plan first; the recording is read against that plan.';
    return;
  }
  const json = /\.json$/i.test(file.name) || file.type === 'application/json';
  const q = new URLSearchParams({ [target.key]: target.id });
  if ($('import-align').checked) q.set('align', 'auto');
  const headers = { 'Content-Type': json ? 'application/json' : 'text/csv', Accept: 'application/json' };
  const token = apiToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  $('hist-note').textContent = `Importing ${file.name} against ${target.text}…`;
  probe.importing = true;
  let resp;
  let data = null;
  try {
    const body = await file.text();
    resp = await fetch(`/v1/recordings?${q}`, { method: 'POST', headers, body, cache: 'no-store' });
    data = await resp.json().catch(() => null);
  } catch {
    probe.importing = false;
    goOffline();
    strip.textContent = `Import recording (${file.name}): the server is unreachable.`;
    updateCompareButton();
    return;
  }
  probe.importing = false;
  if (!resp.ok) {
    const err = apiError({ status: resp.status, data, retryAfter: resp.headers.get('retry-after') });
    probe.lastImportError = { code: err.code, field: err.field, message: err.message, status: resp.status };
    strip.textContent = `Import recording (${file.name}) failed: ${err.field ? `${err.field}: ` : ''}${err.message}`;
    $('hist-note').textContent = strip.textContent;
    strip.scrollIntoView({ behavior: 'smooth', block: 'nearest' });
    return;
  }
  probe.lastImport = { id: data.id, source: data.source, align_offset_s: data.align_offset_s };
  await loadHistory();
  await openFlight(data.id);
  const off = Number(data.align_offset_s);
  $('hist-note').textContent = `Imported ${file.name} as recorded flight ${shortId(data.id)}${Number.isFinite(off) && off !== 0 ? ` (aligned: log time − ${fmt(off, 3)} s)` : ''}.`;
}

// ---------------------------------------------------------------- rotors
function buildRotors() {
  const wrap = $('rotor-bars');
  wrap.replaceChildren();
  for (let i = 0; i < 4; i++) {
    wrap.append(
      el(
        'div',
        { class: 'rotor', 'data-sat': 'false' },
        el('span', { class: 'rl', text: `M${i + 1}` }),
        el(
          'div',
          { class: 'rtrack', role: 'meter', 'aria-label': `Rotor ${i + 1} speed`, 'aria-valuemin': '0', 'aria-valuemax': String(ROTOR_MAX_DEFAULT), 'aria-valuenow': '0' },
          el('div', { class: 'rfill' }),
          el('div', { class: 'rhover', style: `left:${((HOVER_RAD_S / ROTOR_MAX_DEFAULT) * 100).toFixed(1)}%` }),
        ),
        el('span', { class: 'rv', text: '—' }),
      ),
    );
  }
}

function updateRotors(frame) {
  const max = state.rotorMax;
  $('rotor-max').textContent = String(Math.round(max));
  const rows = $('rotor-bars').children;
  for (let i = 0; i < 4; i++) {
    const row = rows[i];
    const track = row.children[1];
    const fill = track.children[0];
    const w = frame && frame.rotor_speeds ? Number(frame.rotor_speeds[i]) : NaN;
    const sat = Number.isFinite(w) && !!frame.saturated && (w >= max * 0.999 || w <= state.rotorMin + 1e-6);
    fill.style.width = Number.isFinite(w) ? `${Math.max(0, Math.min(100, (w / max) * 100)).toFixed(1)}%` : '0%';
    track.children[1].style.left = `${Math.min(100, (HOVER_RAD_S / max) * 100).toFixed(1)}%`;
    track.setAttribute('aria-valuemax', String(Math.round(max)));
    track.setAttribute('aria-valuenow', Number.isFinite(w) ? String(Math.round(w)) : '0');
    row.dataset.sat = String(sat);
    row.children[2].textContent = Number.isFinite(w) ? String(Math.round(w)) : '—';
  }
  const flag = $('sat-flag');
  const on = !!(frame && frame.saturated);
  flag.dataset.on = String(on);
  flag.textContent = frame ? (on ? 'SATURATED: the mixer clamped a rotor' : 'not saturated') : 'no data';
}

function updateReadout(frame) {
  const e = frame && frame.euler;
  $('ro-roll').textContent = e ? `${fmt(e[0] * DEG, 1)}°` : '—';
  $('ro-pitch').textContent = e ? `${fmt(e[1] * DEG, 1)}°` : '—';
  $('ro-yaw').textContent = e ? `${fmt(e[2] * DEG, 1)}°` : '—';
  const v = frame && frame.velocity;
  $('ro-speed').textContent = v ? `${fmt(Math.hypot(v[0], v[1], v[2]))} m/s` : '—';
  $('ro-thrust').textContent = frame ? `${fmt(frame.thrust, 3)} N` : '—';
  const p = frame && frame.position;
  const d = frame && frame.desired && frame.desired.position;
  $('ro-err').textContent = p && d ? fmtErr(errorNorm(p, d)) : '—';
}

// ---------------------------------------------------------------- drawing
let rafPending = false;

function scheduleDraw() {
  if (rafPending) return;
  rafPending = true;
  requestAnimationFrame(draw);
}

function currentFrame() {
  const fl = state.flight;
  if (!fl || !fl.frames.length) return null;
  if (state.cursorT != null && fl.done) {
    const i = fl.pos.indexAt(state.cursorT);
    return fl.frames[Math.max(0, i)];
  }
  return fl.frames[fl.frames.length - 1];
}

function draw() {
  rafPending = false;
  if (currentView() === 'studies') {
    // the flight view is hidden (its canvases have no size): draw it when it is back
    drawStudy();
    probe.draws += 1;
    return;
  }
  const fl = state.flight;
  const pt = state.planTracks;
  const frame = currentFrame();
  const box = new Box();
  if (pt) box.addTrack(pt.pos);
  if (fl) {
    box.addTrack(fl.pos);
    box.addTrack(fl.dpos);
  }
  for (const m of state.markers) box.addPoint(m.p);
  const world = currentWorldSpec();
  if (world) addWorld(box, world);
  for (const li of document.querySelectorAll('.legend-world')) li.hidden = !world;
  $('legend-collision').hidden = !(world && world.collision);

  $('legend-planned').hidden = !(pt && fl);
  const planStyle = fl ? { color: COLORS.planned, width: 4 } : { color: state.planStale ? COLORS.stale : COLORS.desired, width: 2 };
  const lines = [];
  if (pt) lines.push({ track: pt.pos, ...planStyle });
  if (fl) {
    // actual under desired, so both stay visible where they coincide
    lines.push({ track: fl.pos, color: COLORS.actual, width: 2.6 });
    lines.push({ track: fl.dpos, color: COLORS.desired, width: 1.2 });
  }
  const dots = frame ? [{ p: frame.position }] : [];
  const empty = 'Press Plan or Fly';
  const drawn = {};
  drawn.xy = drawPath($('c-xy'), { ia: 0, ib: 1, xlabel: 'x (m)', ylabel: 'y (m)', box, lines, markers: state.markers, dots, empty, world });
  drawn.xz = drawPath($('c-xz'), { ia: 0, ib: 2, xlabel: 'x (m)', ylabel: 'z (m)', box, lines, markers: state.markers, dots, empty, world });
  drawn.iso = drawIso($('c-iso'), state.view, {
    world,
    box,
    lines,
    markers: state.markers,
    shadow: fl && fl.pos.n ? fl.pos : pt ? pt.pos : null,
    vehicle: frame ? { p: frame.position, q: frame.orientation } : null,
    empty,
  });

  let tmax = 0;
  if (state.plan) tmax = state.plan.duration_s + (fl ? settleOf(fl) : 0);
  if (fl) {
    if (fl.lastT > tmax) tmax = fl.lastT;
    if (fl.report && fl.report.sim_time_s > tmax) tmax = fl.report.sim_time_s;
  }
  const cursor = frame ? frame.t : null;
  const series = (planKey, dKey, aKey) => {
    const s = [];
    if (pt) s.push({ track: pt[planKey], ...planStyle });
    if (fl) {
      s.push({ track: fl[aKey], color: COLORS.actual, width: 2.4 });
      s.push({ track: fl[dKey], color: COLORS.desired, width: 1.1 });
    }
    return s;
  };
  drawTime($('c-pos'), { tmax, unit: 'position (m)', series: series('pos', 'dpos', 'pos'), cursor, empty, minSpan: 0.2 });
  drawTime($('c-vel'), { tmax, unit: 'velocity (m/s)', series: series('vel', 'dvel', 'vel'), cursor, empty, minSpan: 0.2 });
  drawTime($('c-acc'), { tmax, unit: 'acceleration (m/s²)', series: series('acc', 'dacc', 'acc'), cursor, empty, minSpan: 0.5 });
  drawExtras(fl, tmax, cursor, empty);
  const rms = fl && fl.report ? fl.report.position_rms_error_m : NaN;
  drawError($('c-err'), {
    tmax,
    series: fl ? [{ track: fl.err, color: COLORS.error, width: 1.8 }] : [],
    lines: Number.isFinite(rms) ? [{ v: rms, color: COLORS.muted, label: `RMS ${fmtErr(rms)}` }] : [],
    cursor,
    empty: fl ? 'Waiting for telemetry' : 'Fly to see the tracking error',
  });

  probe.world = world
    ? { blocks: world.blocks.length, routePoints: (world.route || []).length, margin: world.margin, collision: world.collision || null, drawn }
    : null;

  drawAttitude($('c-att'), frame ? frame.euler : null);
  updateRotors(frame);
  updateReadout(frame);
  if (statusDirty || fl) {
    renderFlightStatus();
    statusDirty = false;
  }
  if (state.compare) {
    const [a, b] = state.compare.items;
    drawCompare($('c-compare'), state.compare.items);
    drawSingle($('c-cmp-a'), a);
    drawSingle($('c-cmp-b'), b);
    drawError($('c-cmp-err'), {
      tmax: Math.max(a.err.lastT || 0, b.err.lastT || 0),
      series: [
        { track: a.err, color: a.color, width: 1.8 },
        { track: b.err, color: b.color, width: 1.8 },
      ],
      cursor: null,
      empty: 'No telemetry',
    });
  }

  probe.draws += 1;
  probe.framesDrawn = fl ? fl.frames.length : 0;
  document.body.dataset.framesDrawn = String(probe.framesDrawn);
}

/** s(t), the battery and the wind beside the six panels, each only when the flight has it. */
function drawExtras(fl, tmax, cursor, empty) {
  const shown = {
    scale: !!fl && fl.scale.n > 0,
    battery: !!fl && fl.batt.n > 0,
    wind: !!fl && fl.wind.n > 0,
  };
  $('p-scale').hidden = !shown.scale;
  $('p-battery').hidden = !shown.battery;
  $('p-wind').hidden = !shown.wind;
  $('extras').hidden = !(shown.scale || shown.battery || shown.wind);
  if (shown.scale) drawTime($('c-scale'), { tmax, unit: 'time scale s', labels: ['s'], ranges: [[0, 1]], series: [{ track: fl.scale, color: COLORS.error, width: 2 }], cursor, empty });
  if (shown.battery) {
    drawTime($('c-battery'), {
      tmax,
      unit: 'battery',
      labels: ['V (V)', 'SoC (%)', 'I (A)'],
      ranges: [null, null, [0, 0]],
      minSpan: 0.1,
      series: [{ track: fl.batt, color: COLORS.a, width: 2 }],
      cursor,
      empty,
    });
  }
  if (shown.wind) drawTime($('c-wind'), { tmax, unit: 'wind (m/s)', ranges: [[0, 0], [0, 0], [0, 0]], series: [{ track: fl.wind, color: COLORS.b, width: 1.6 }], cursor, empty, minSpan: 0.5 });
  probe.extras = { shown, points: { time_scale: fl ? fl.scale.n : 0, battery: fl ? fl.batt.n : 0, wind: fl ? fl.wind.n : 0 } };
}

/**
 * The world the three path views show, or null: a flight's own (from its request), else the
 * map-file box as it is now (so a loaded world shows before planning), else the plan's. The
 * route and the margin come from the plan on show, the collision from the flight's report.
 */
function currentWorldSpec() {
  const fl = state.flight;
  let doc = null;
  if (fl) doc = fl.request && typeof fl.request.world === 'object' ? fl.request.world : null;
  else {
    const w = parseWorld($('world').value);
    doc = w.world || state.planWorld;
  }
  const v = worldView(doc);
  if (!v) return null;
  const plan = !fl || fl.mode === 'live' ? state.plan : null;
  const route = plan && plan.route && Array.isArray(plan.route.points) ? plan.route.points : [];
  const showRoute = plan && !state.planStale;
  v.route = showRoute || fl ? route : [];
  v.routeWaypoints = (showRoute || fl) && plan && plan.route && Array.isArray(plan.route.waypoints) ? plan.route.waypoints : [];
  const margin = plan && Number.isFinite(plan.margin_m) ? plan.margin_m : v.margin;
  v.margin = $('show-margin').checked ? margin : 0;
  const r = fl && fl.report;
  if (r && r.collision && Array.isArray(r.collision.point)) v.collision = r.collision.point;
  else if (!fl && plan && plan.safe === false && plan.unsafe_segment && Array.isArray(plan.unsafe_segment.point)) v.collision = plan.unsafe_segment.point;
  return v;
}

/** One compared flight's top view: desired blue, actual red, as the main panels. */
function drawSingle(canvas, item) {
  const box = new Box().addTrack(item.actual).addTrack(item.desired);
  drawPath(canvas, {
    ia: 0,
    ib: 1,
    xlabel: 'x (m)',
    ylabel: 'y (m)',
    box,
    lines: [
      { track: item.actual, color: COLORS.actual, width: 2.4 },
      { track: item.desired, color: COLORS.desired, width: 1.1 },
    ],
    markers: [],
    empty: 'No telemetry',
  });
}

function settleOf(fl) {
  const s = fl.request && fl.request.sim && fl.request.sim.settle_time_s;
  return typeof s === 'number' ? s : DEFAULT_SETTLE_S;
}

// ---------------------------------------------------------------- 3-D view interaction
function setupIso() {
  const c = $('c-iso');
  let drag = null;
  c.addEventListener('pointerdown', (ev) => {
    drag = { x: ev.clientX, y: ev.clientY, az: state.view.az, el: state.view.el };
    c.setPointerCapture(ev.pointerId);
    c.classList.add('dragging');
  });
  c.addEventListener('pointermove', (ev) => {
    if (!drag) return;
    state.view.az = drag.az - (ev.clientX - drag.x) * 0.01;
    state.view.el = clampEl(drag.el + (ev.clientY - drag.y) * 0.01);
    scheduleDraw();
  });
  const end = () => {
    drag = null;
    c.classList.remove('dragging');
  };
  c.addEventListener('pointerup', end);
  c.addEventListener('pointercancel', end);
  c.addEventListener('keydown', (ev) => {
    const step = ((ev.shiftKey ? 15 : 5) * Math.PI) / 180;
    const v = state.view;
    switch (ev.key) {
      case 'ArrowLeft':
        v.az += step;
        break;
      case 'ArrowRight':
        v.az -= step;
        break;
      case 'ArrowUp':
        v.el = clampEl(v.el + step);
        break;
      case 'ArrowDown':
        v.el = clampEl(v.el - step);
        break;
      case 'Home':
        Object.assign(v, ISO_DEFAULT);
        break;
      default:
        return;
    }
    ev.preventDefault();
    scheduleDraw();
  });
}

function clampEl(v) {
  const lim = (89 * Math.PI) / 180;
  return Math.max(-lim, Math.min(lim, v));
}

// ---------------------------------------------------------------- views (Flights, Studies)
function currentView() {
  return $('view-studies').hidden ? 'flights' : 'studies';
}

function switchView(name, { focus = false } = {}) {
  for (const [v, tab] of [['flights', 'tab-flights'], ['studies', 'tab-studies']]) {
    const on = v === name;
    $(`view-${v}`).hidden = !on;
    $(tab).setAttribute('aria-selected', String(on));
    $(tab).tabIndex = on ? 0 : -1;
  }
  if (focus) $(`tab-${name}`).focus();
  probe.view = name;
  if (name === 'studies') {
    loadStudies();
    study.dirty = true;
  }
  scheduleDraw();
}

function setupTabs() {
  const tabs = [$('tab-flights'), $('tab-studies')];
  tabs.forEach((t, i) => {
    t.addEventListener('click', () => switchView(i ? 'studies' : 'flights'));
    t.addEventListener('keydown', (ev) => {
      let j = null;
      if (ev.key === 'ArrowRight') j = (i + 1) % tabs.length;
      else if (ev.key === 'ArrowLeft') j = (i + tabs.length - 1) % tabs.length;
      else if (ev.key === 'Home') j = 0;
      else if (ev.key === 'End') j = tabs.length - 1;
      if (j == null) return;
      ev.preventDefault();
      switchView(j ? 'studies' : 'flights', { focus: true });
    });
  });
}

// ---------------------------------------------------------------- studies
// POST/GET /v1/studies, /runs, /front, /live, /cancel, DELETE, /runs/{i}/fly. The scatter
// plots every run (fetched from /runs pages) by the study's first two objectives; the
// front (from /front, or from the live progress while it runs) is joined and its runs
// ringed. Runs without a value for an objective sit in the gutters above and right of
// the plot, and the legend counts them.
const STUDY_EXAMPLES = [
  {
    id: 'k_t_sweep',
    name: 'k_t sweep, 8 values × 20 seeds (examples/studies/k_t_sweep.json, 160 runs)',
    doc: {"base":{"name":"k_t sweep","waypoints":[[0,0,1],[2,0,1],[2,2,1],[2,2,2],[0,2,2],[0,0,2],[0,0,1]],"planner":{"degree":5,"time_allocation":"log"},"sim":{"settle_time_s":1,"noise":{"position_std_m":0.005,"velocity_std_mps":0.02,"attitude_std_rad":0.005,"rate_std_radps":0.05}}},"parameters":[{"path":"planner.k_t","range":[0.2,1.6],"steps":8},{"path":"sim.noise.seed","seeds":20}],"design":"grid","seed":1,"objectives":["flight_time_s","position_rms_error_m"]},
  },
  {
    id: 'quick',
    name: 'Quick check: k_t 0.4, 0.8, 1.5 × 2 seeds on a short path (6 runs)',
    doc: {"base":{"name":"quick k_t check","waypoints":[[0,0,1],[1,0,1],[1,1,1]],"sim":{"settle_time_s":0.3,"noise":{"position_std_m":0.005,"velocity_std_mps":0.02}}},"parameters":[{"path":"planner.k_t","values":[0.4,0.8,1.5]},{"path":"sim.noise.seed","seeds":2}],"design":"grid","seed":1,"objectives":["flight_time_s","position_rms_error_m"],"keep_telemetry":"none"},
  },
];

const study = {
  list: [],
  id: null,
  meta: null, // GET /v1/studies/{id}
  runs: [],
  front: [], // front items
  objectives: [],
  ws: null,
  done: false,
  marks: [],
  points: [],
  selected: -1,
  hover: -1,
  sort: { key: null, dir: 1 },
  fetchSeq: 0,
  runsTimer: null,
  lastRunsFetch: 0,
  dirty: true,
  retries: 0,
};

const ACTIVE_STUDY = new Set(['queued', 'running']);
const objField = (name) => String(name).replace(/^-/, '');
const studyLabel = (s) => (s && typeof s.name === 'string' && s.name.trim() ? s.name.trim() : shortId(s && s.id));

function fmtVal(v) {
  if (typeof v === 'number') return Number.isInteger(v) ? String(v) : Math.abs(v) >= 100 ? v.toFixed(1) : Math.abs(v) >= 0.01 ? v.toPrecision(4).replace(/\.?0+$/, '') : v.toPrecision(3);
  if (v == null) return '—';
  return typeof v === 'object' ? JSON.stringify(v) : String(v);
}

function fmtDuration(s) {
  if (!num(s)) return '—';
  if (s < 60) return `${Math.ceil(s)} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  return `${Math.floor(s / 3600)} h ${Math.round((s % 3600) / 60)} min`;
}

async function loadStudies() {
  let res;
  try {
    res = await api('/v1/studies?limit=50');
  } catch {
    return;
  }
  clearTimeout(loadStudies.timer);
  if (!res.ok) {
    $('studies-note').textContent = `Could not load the studies: ${apiError(res).message}`;
    return;
  }
  study.list = res.data.items || [];
  renderStudies();
  if (study.list.some((s) => ACTIVE_STUDY.has(s.status))) loadStudies.timer = setTimeout(() => currentView() === 'studies' && loadStudies(), 4000);
}

function renderStudies() {
  const body = $('studies-body');
  probe.studies = study.list.map((s) => ({ id: s.id, status: s.status }));
  if (!study.list.length) {
    body.replaceChildren(el('tr', {}, el('td', { colspan: '5', class: 'muted', text: 'No studies yet. Submit one and it appears here.' })));
    return;
  }
  body.replaceChildren(
    ...study.list.map((s) => {
      const who = `${studyLabel(s)} of ${fmtTime(s.created_at)}`;
      return el(
        'tr',
        { 'data-id': s.id, 'data-status': s.status, class: s.id === study.id ? 'current-study' : null },
        el('td', { class: 'who' }, el('time', { datetime: s.created_at, text: fmtTime(s.created_at) }), el('br'), s.name ? [el('span', { class: 'fname', text: s.name }), ' '] : null, idCode(s.id)),
        el('td', {}, el('span', { class: `badge st-${s.status}`, text: s.status })),
        el('td', { class: 'num', text: `${s.runs_done} / ${s.runs_total}` }),
        el('td', { class: 'num', text: String(s.runs_failed) }),
        el('td', {}, el('button', { type: 'button', class: 'small secondary open-btn', onclick: () => openStudy(s.id), text: 'Open', 'aria-label': `Open the study ${who}` })),
      );
    }),
  );
}

async function onStudySubmit(ev) {
  ev?.preventDefault();
  const err = $('err-study');
  const docErr = $('err-study-doc');
  err.textContent = '';
  docErr.textContent = '';
  $('study-doc').removeAttribute('aria-invalid');
  let doc;
  try {
    doc = JSON.parse($('study-doc').value);
  } catch (e) {
    docErr.textContent = `This is not valid JSON: ${e.message}`;
    $('study-doc').setAttribute('aria-invalid', 'true');
    $('study-doc').focus();
    return;
  }
  if (!doc || typeof doc !== 'object' || Array.isArray(doc)) {
    docErr.textContent = 'A study document is a JSON object with "base", "parameters" and "objectives".';
    $('study-doc').setAttribute('aria-invalid', 'true');
    return;
  }
  const name = $('study-name').value.trim();
  const q = name ? `?name=${encodeURIComponent(name)}` : '';
  $('study-submit').disabled = true;
  let res;
  try {
    res = await api(`/v1/studies${q}`, { method: 'POST', body: doc });
  } catch (e) {
    err.textContent = e.message;
    return;
  } finally {
    $('study-submit').disabled = false;
  }
  if (!res.ok) {
    const e = apiError(res);
    probe.lastStudyError = e;
    docErr.textContent = `${e.field ? `${e.field}: ` : ''}${e.message}`;
    $('study-doc').setAttribute('aria-invalid', 'true');
    return;
  }
  probe.studySubmitted = res.data.id;
  await loadStudies();
  openStudy(res.data.id);
}

function closeStudy() {
  if (study.ws) {
    study.ws.leaving = true;
    study.ws.close();
  }
  study.ws = null;
  clearTimeout(study.runsTimer);
  Object.assign(study, { id: null, meta: null, runs: [], front: [], objectives: [], done: false, marks: [], points: [], selected: -1, hover: -1, retries: 0, runsTimer: null });
  study.fetchSeq += 1;
  $('study-tip').hidden = true;
}

async function openStudy(id) {
  closeStudy();
  study.id = id;
  study.sort = { key: null, dir: 1 };
  probe.study = { id, status: null, runs: 0, marks: 0, frontMarks: 0, frontPoints: 0, done: false };
  $('study-card').hidden = false;
  $('study-note').textContent = '';
  renderStudies();
  let res;
  try {
    res = await api(`/v1/studies/${encodeURIComponent(id)}`);
  } catch {
    return;
  }
  if (study.id !== id) return;
  if (!res.ok) {
    $('study-note').textContent = apiError(res).message;
    return;
  }
  setStudyMeta(res.data);
  await fetchRunsAndFront();
  if (study.id !== id) return;
  if (ACTIVE_STUDY.has(res.data.status)) openStudyLive(id);
  else {
    study.done = true;
    probe.study.settled = true;
  }
  renderStudyProgress();
  $('study-card').scrollIntoView({ behavior: 'smooth', block: 'nearest' });
}

function setStudyMeta(meta) {
  const prevDoc = study.meta && study.meta.document;
  study.meta = { ...meta, document: meta.document || prevDoc };
  const doc = study.meta.document || {};
  study.objectives = Array.isArray(doc.objectives) && doc.objectives.length ? doc.objectives.map(String) : study.objectives;
  $('study-card').dataset.status = meta.status;
  $('study-h').replaceChildren(...['Study ', meta.name ? el('span', { class: 'fname', text: meta.name }) : null, meta.name ? ' ' : null, idCode(meta.id, null)].filter((c) => c != null));
  $('study-cancel').hidden = !ACTIVE_STUDY.has(meta.status);
  study.dirty = true;
  renderStudyProgress();
}

function studyLiveUrl(id) {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  const token = apiToken();
  const q = token ? `?token=${encodeURIComponent(token)}` : '';
  return `${proto}//${location.host}/v1/studies/${encodeURIComponent(id)}/live${q}`;
}

function openStudyLive(id) {
  if (!state.online || study.id !== id || study.done) return;
  const ws = new WebSocket(studyLiveUrl(id));
  study.ws = ws;
  ws.onmessage = (ev) => {
    let msg;
    try {
      msg = JSON.parse(ev.data);
    } catch {
      return;
    }
    if (study.id !== id) return;
    study.retries = 0;
    if (msg.type === 'progress') onStudyProgress(msg.progress || {});
    else if (msg.type === 'done') onStudyDone(msg.study);
  };
  ws.onclose = () => {
    if (study.ws === ws) study.ws = null;
    if (ws.leaving || study.done || study.id !== id) return;
    // closed early (the server went away or restarted): come back
    study.retries += 1;
    setTimeout(() => study.id === id && !study.ws && !study.done && openStudyLive(id), Math.min(1000 * 2 ** (study.retries - 1), 15000));
  };
}

function onStudyProgress(p) {
  const meta = { ...study.meta, status: p.status || study.meta.status, runs_done: p.runs_done, runs_failed: p.runs_failed, runs_total: p.runs_total ?? study.meta.runs_total, throughput_runs_per_s: p.throughput_runs_per_s, eta_s: p.eta_s, aggregate: p.aggregate || study.meta.aggregate };
  setStudyMeta(meta);
  if (p.front && Array.isArray(p.front.items)) study.front = p.front.items;
  probe.study.progressMessages = (probe.study.progressMessages || 0) + 1;
  // the runs themselves: refetched at most every 1.5 s (5 s for a big study) while it runs
  const gap = (meta.runs_total || 0) > 2000 ? 5000 : 1500;
  if (!study.runsTimer && meta.runs_done !== study.runs.length) {
    // the first runs at once, so the plot does not wait on an empty page
    const wait = study.runs.length ? Math.max(0, study.lastRunsFetch + gap - Date.now()) : 0;
    study.runsTimer = setTimeout(async () => {
      study.runsTimer = null;
      if (!study.done) await fetchRuns();
    }, wait);
  }
  study.dirty = true;
  scheduleDraw();
}

async function onStudyDone(s) {
  study.done = true;
  if (study.ws) {
    study.ws.leaving = true;
    study.ws.close();
  }
  clearTimeout(study.runsTimer);
  study.runsTimer = null;
  const id = study.id;
  let meta = s && s.id ? s : null;
  // the store may not have the final state yet the instant the socket says done
  for (let i = 0; i < 10 && (!meta || ACTIVE_STUDY.has(meta.status)); i++) {
    if (meta) await new Promise((r) => setTimeout(r, 200));
    try {
      const res = await api(`/v1/studies/${encodeURIComponent(id)}`);
      if (res.ok) meta = res.data;
    } catch {
      return;
    }
    if (study.id !== id) return;
  }
  if (meta) setStudyMeta(meta);
  await fetchRunsAndFront();
  if (study.id === id && probe.study) probe.study.settled = true;
  loadStudies();
}

async function fetchRunsAndFront() {
  await fetchRuns();
  await fetchFront();
}

async function fetchRuns() {
  const id = study.id;
  const seq = ++study.fetchSeq;
  study.lastRunsFetch = Date.now();
  const all = [];
  let cursor = null;
  for (let page = 0; page < 100; page++) {
    const q = new URLSearchParams({ limit: '500' });
    if (cursor) q.set('cursor', cursor);
    let res;
    try {
      res = await api(`/v1/studies/${encodeURIComponent(id)}/runs?${q}`);
    } catch {
      return;
    }
    if (study.id !== id || seq !== study.fetchSeq) return;
    if (!res.ok) {
      $('study-note').textContent = `Could not read the runs: ${apiError(res).message}`;
      return;
    }
    all.push(...(res.data.items || []));
    cursor = res.data.next_cursor;
    if (!cursor) break;
  }
  study.runs = all;
  study.dirty = true;
  scheduleDraw();
}

async function fetchFront() {
  const id = study.id;
  let res;
  try {
    res = await api(`/v1/studies/${encodeURIComponent(id)}/front`);
  } catch {
    return;
  }
  if (study.id !== id || !res.ok) return;
  study.front = res.data.items || [];
  if (Array.isArray(res.data.objectives) && res.data.objectives.length) study.objectives = res.data.objectives;
  study.dirty = true;
  scheduleDraw();
}

function renderStudyProgress() {
  const m = study.meta;
  if (!m) return;
  const total = Number(m.runs_total) || 0;
  const done = Number(m.runs_done) || 0;
  const bar = $('study-bar');
  bar.setAttribute('aria-valuemax', String(total || 1));
  bar.setAttribute('aria-valuenow', String(done));
  $('study-fill').style.width = `${total ? Math.min(100, (done / total) * 100).toFixed(1) : 0}%`;
  const bits = [`${done} of ${total} runs`];
  if (m.runs_failed) bits.push(`${m.runs_failed} not completed`);
  if (ACTIVE_STUDY.has(m.status)) {
    if (num(m.throughput_runs_per_s)) bits.push(`${m.throughput_runs_per_s.toFixed(1)} runs/s`);
    if (num(m.eta_s)) bits.push(`ETA ${fmtDuration(m.eta_s)}`);
  }
  $('study-progress-text').textContent = bits.join(' · ');
  const status = [el('span', { class: `badge st-${m.status}`, text: m.status }), ' ', m.status === 'running' ? 'Live: following its progress' : m.status === 'queued' ? 'waiting for workers (flights go first)' : `finished${m.finished_at ? ` ${fmtTime(m.finished_at)}` : ''}`];
  if (m.error) status.push(` · ${m.error}`);
  $('study-status').replaceChildren(...status);
  const agg = m.aggregate;
  const parts = [];
  if (agg && Array.isArray(agg.objectives)) {
    for (const o of agg.objectives) if (o.count) parts.push(`${o.name}: min ${fmtVal(o.min)} · median ${fmtVal(o.median)} · p95 ${fmtVal(o.p95)} · max ${fmtVal(o.max)} (${o.count} completed)`);
  }
  $('study-aggregate').textContent = parts.join('; ');
  Object.assign(probe.study || (probe.study = {}), { status: m.status, runsDone: done, runsTotal: total, runsFailed: m.runs_failed, progressText: $('study-progress-text').textContent, done: study.done && !ACTIVE_STUDY.has(m.status) });
}

/** The parameters that name a front point (its seed left out), as a key. */
function frontKey(params, keys) {
  return JSON.stringify(keys.map((k) => params && params[k]));
}

function studyAxes() {
  const objs = study.objectives.length ? study.objectives : ['flight_time_s', 'position_rms_error_m'];
  if (objs.length >= 2) return { x: objField(objs[0]), y: objField(objs[1]), xlabel: objs[0], ylabel: objs[1] };
  return { x: null, y: objField(objs[0]), xlabel: 'run index', ylabel: objs[0] };
}

function runValue(run, field) {
  if (field == null) return run.index;
  const v = run.report && run.report[field];
  return num(v) ? v : NaN;
}

function outcomeShape(o) {
  if (o === 'completed') return 'circle';
  if (o === 'error') return 'cross';
  return 'triangle';
}

function drawStudy() {
  if (currentView() !== 'studies' || !study.id) return;
  const ax = studyAxes();
  const keys = study.front.length ? Object.keys(study.front[0].parameters || {}) : [];
  const frontKeys = new Set(study.front.map((f) => frontKey(f.parameters, keys)));
  const points = study.runs.map((r) => ({
    x: runValue(r, ax.x),
    y: runValue(r, ax.y),
    color: OUTCOME_COLORS[r.outcome] || OUTCOME_OTHER,
    shape: outcomeShape(r.outcome),
    front: r.outcome === 'completed' && frontKeys.size > 0 && frontKeys.has(frontKey(r.parameters, keys)),
  }));
  const front = study.front.map((f) => {
    const o = f.objectives || {};
    const fx = ax.x == null ? f.index : o[ax.x] ?? (f.report && f.report[ax.x]);
    const fy = o[ax.y] ?? (f.report && f.report[ax.y]);
    return [Number(fx), Number(fy)];
  });
  study.points = points;
  const out = drawScatter($('c-study'), { xlabel: ax.xlabel, ylabel: ax.ylabel, points, front, selected: study.selected, empty: study.meta && ACTIVE_STUDY.has(study.meta.status) ? 'Waiting for the first runs…' : 'No runs' });
  study.marks = out.marks;
  $('scatter-cap').textContent = `${ax.ylabel} against ${ax.xlabel}: every run (${study.runs.length})`;
  if (study.dirty) {
    renderStudyLegend(points, out);
    renderFrontTable();
    study.dirty = false;
  }
  const byOutcome = {};
  for (const r of study.runs) byOutcome[r.outcome] = (byOutcome[r.outcome] || 0) + 1;
  Object.assign(probe.study, {
    runs: study.runs.length,
    marks: out.marks.length,
    frontMarks: out.frontMarks,
    frontPoints: study.front.length,
    gutter: out.gutter,
    outcomes: byOutcome,
    colors: Object.fromEntries(Object.keys(byOutcome).map((o) => [o, OUTCOME_COLORS[o] || OUTCOME_OTHER])),
    // where each run is drawn (CSS px in the canvas), for tests
    at: out.marks.map((m) => ({ index: study.runs[m.i].index, x: m.x, y: m.y, outcome: study.runs[m.i].outcome, front: points[m.i].front, gutter: m.gutter })),
  });
  if (study.selected >= 0 || study.hover >= 0) showStudyTip(study.hover >= 0 ? study.hover : study.selected);
}

function renderStudyLegend(points, out) {
  const counts = {};
  for (const r of study.runs) counts[r.outcome] = (counts[r.outcome] || 0) + 1;
  const names = Object.keys(counts).sort((a, b) => (a === 'completed' ? -1 : b === 'completed' ? 1 : a.localeCompare(b)));
  const items = names.map((o) => {
    const shape = outcomeShape(o);
    const color = OUTCOME_COLORS[o] || OUTCOME_OTHER;
    const mk = shape === 'cross' ? el('span', { class: 'mk mk-x', style: `color:${color}`, 'aria-hidden': 'true', text: '×' }) : el('span', { class: `mk ${shape === 'triangle' ? 'mk-tri' : 'mk-run'}`, style: shape === 'triangle' ? `color:${color}` : `background:${color}`, 'aria-hidden': 'true' });
    return el('li', { 'data-outcome': o, 'data-color': color }, mk, `${o.replace(/_/g, ' ')} (${counts[o]})`);
  });
  if (study.front.length) {
    items.push(el('li', { 'data-front': 'true' }, el('span', { class: 'sw sw-front', 'aria-hidden': 'true' }), el('span', { class: 'mk mk-front', 'aria-hidden': 'true' }), `front: ${study.front.length} point${study.front.length === 1 ? '' : 's'} (joined; its ${out.frontMarks} run${out.frontMarks === 1 ? '' : 's'} ringed)`));
  }
  const missing = points.filter((p) => !num(p.x) || !num(p.y)).length;
  if (missing) items.push(el('li', { 'data-missing': String(missing) }, `${missing} run${missing === 1 ? '' : 's'} without a value: on the dashed edges above and right of the plot`));
  $('study-legend').replaceChildren(...items);
}

function frontColumns() {
  const f0 = study.front[0] || {};
  const params = Object.keys(f0.parameters || {});
  const objs = study.objectives.length ? study.objectives : Object.keys(f0.objectives || {});
  const cols = [{ key: 'index', label: 'Run', value: (f) => f.index }];
  for (const p of params) cols.push({ key: `p:${p}`, label: p, value: (f) => f.parameters[p] });
  for (const o of objs) {
    const field = objField(o);
    cols.push({ key: `o:${field}`, label: o, value: (f) => (f.objectives || {})[field], spread: (f) => (f.spread || {})[field] });
  }
  if (study.front.some((f) => f.seeds > 1)) cols.push({ key: 'seeds', label: 'Seeds', value: (f) => f.seeds });
  return cols;
}

function renderFrontTable() {
  const table = $('front-table');
  if (!study.front.length) {
    table.replaceChildren(el('tbody', {}, el('tr', {}, el('td', { class: 'muted', text: !study.runs.length ? 'No runs yet.' : study.runs.some((r) => r.outcome === 'completed') ? 'No front yet: a parameter point joins it once all its seeds are flown.' : 'No completed run yet: no front.' }))));
    return;
  }
  const cols = frontColumns();
  const { key, dir } = study.sort;
  const col = cols.find((c) => c.key === key);
  const rows = study.front.slice();
  if (col) {
    rows.sort((a, b) => {
      const va = col.value(a);
      const vb = col.value(b);
      const c = typeof va === 'number' && typeof vb === 'number' ? va - vb : String(va).localeCompare(String(vb));
      return c * dir || a.index - b.index;
    });
  }
  const head = el(
    'thead',
    {},
    el(
      'tr',
      {},
      cols.map((c) =>
        el(
          'th',
          { scope: 'col', class: c.key === 'index' || c.key.startsWith('p:') ? null : 'num', 'data-key': c.key, 'aria-sort': c.key === key ? (dir > 0 ? 'ascending' : 'descending') : 'none' },
          el('button', {
            type: 'button',
            class: 'sort',
            text: c.label,
            'aria-label': `Sort the front by ${c.label}${c.key === key ? (dir > 0 ? ', now ascending' : ', now descending') : ''}`,
            onclick: () => {
              study.sort = { key: c.key, dir: study.sort.key === c.key ? -study.sort.dir : 1 };
              renderFrontTable();
              const th = $('front-table').querySelector(`th[data-key="${CSS.escape(c.key)}"] button`);
              if (th) th.focus();
            },
          }),
        ),
      ),
      el('th', { scope: 'col' }, el('span', { class: 'sr', text: 'Fly' })),
    ),
  );
  const body = el(
    'tbody',
    {},
    rows.map((f) =>
      el(
        'tr',
        { 'data-index': String(f.index) },
        cols.map((c) => {
          const v = c.value(f);
          const sp = c.spread && c.spread(f);
          return el('td', { class: c.key === 'index' || c.key.startsWith('p:') ? null : 'num', 'data-key': c.key, 'data-v': typeof v === 'number' ? String(v) : null, text: `${fmtVal(v)}${num(sp) ? ` ± ${fmtVal(sp)}` : ''}` });
        }),
        el('td', {}, el('button', { type: 'button', class: 'small secondary', onclick: () => flyStudyRun(f.index), text: 'Fly', 'aria-label': `Fly run ${f.index} again and watch it` })),
      ),
    ),
  );
  table.replaceChildren(head, body);
}

function studyTipHtml(run, others) {
  const ax = studyAxes();
  const tip = [el('b', { text: `Run ${run.index}` }), ` · ${String(run.outcome).replace(/_/g, ' ')}`];
  for (const [k, v] of Object.entries(run.parameters || {})) tip.push(el('br'), `${k} = ${fmtVal(v)}`);
  for (const f of [ax.x, ax.y]) {
    if (f == null) continue;
    const v = runValue(run, f);
    tip.push(el('br'), `${f} = ${num(v) ? fmtVal(v) : 'no value'}`);
  }
  if (run.error) tip.push(el('br'), `error: ${run.error}`);
  if (others && others.length) tip.push(el('br'), el('span', { class: 'tip-hint', text: `also here: run${others.length === 1 ? '' : 's'} ${others.join(', ')}` }));
  tip.push(el('br'), el('span', { class: 'tip-hint', text: 'Click (or Enter) to fly it again' }));
  return tip;
}

/** The other runs drawn on top of mark i (within 3 px): two seeds often coincide. */
function runsAlsoAt(i) {
  const m = study.marks[i];
  return study.marks.filter((o, k) => k !== i && Math.abs(o.x - m.x) <= 3 && Math.abs(o.y - m.y) <= 3).map((o) => study.runs[o.i].index);
}

function showStudyTip(i) {
  const tip = $('study-tip');
  const m = study.marks[i];
  const run = m && study.runs[m.i];
  if (!run) {
    tip.hidden = true;
    probe.study.tip = null;
    return;
  }
  tip.replaceChildren(...studyTipHtml(run, runsAlsoAt(i)));
  tip.hidden = false;
  const c = $('c-study');
  const left = m.x + 14 + tip.offsetWidth > c.clientWidth ? m.x - 14 - tip.offsetWidth : m.x + 14;
  tip.style.left = `${Math.max(0, left)}px`;
  tip.style.top = `${Math.max(0, Math.min(c.clientHeight - tip.offsetHeight, m.y - tip.offsetHeight / 2))}px`;
  probe.study.tip = { index: run.index, text: tip.textContent };
}

function nearestMark(ev) {
  const r = $('c-study').getBoundingClientRect();
  const x = ev.clientX - r.left;
  const y = ev.clientY - r.top;
  let best = -1;
  let bd = 10 * 10;
  study.marks.forEach((m, k) => {
    const d = (m.x - x) ** 2 + (m.y - y) ** 2;
    if (d <= bd) {
      bd = d;
      best = k;
    }
  });
  return best;
}

function setupStudyPlot() {
  const c = $('c-study');
  c.addEventListener('pointermove', (ev) => {
    const k = nearestMark(ev);
    if (k === study.hover) return;
    study.hover = k;
    c.style.cursor = k >= 0 ? 'pointer' : 'crosshair';
    if (k >= 0) showStudyTip(k);
    else if (study.selected >= 0) showStudyTip(study.selected);
    else $('study-tip').hidden = true;
  });
  c.addEventListener('pointerleave', () => {
    study.hover = -1;
    if (study.selected >= 0) showStudyTip(study.selected);
    else $('study-tip').hidden = true;
  });
  c.addEventListener('click', (ev) => {
    const k = nearestMark(ev);
    if (k >= 0) flyStudyRun(study.runs[study.marks[k].i].index);
  });
  c.addEventListener('keydown', (ev) => {
    const n = study.marks.length;
    if (!n) return;
    // left/right walk the runs in the order of the x axis
    const order = study.marks.map((m, k) => k).sort((a, b) => study.marks[a].x - study.marks[b].x || study.marks[a].y - study.marks[b].y);
    const at = order.indexOf(study.selected);
    let next = null;
    if (ev.key === 'ArrowRight' || ev.key === 'ArrowDown') next = order[at < 0 ? 0 : Math.min(n - 1, at + 1)];
    else if (ev.key === 'ArrowLeft' || ev.key === 'ArrowUp') next = order[at < 0 ? n - 1 : Math.max(0, at - 1)];
    else if (ev.key === 'Home') next = order[0];
    else if (ev.key === 'End') next = order[n - 1];
    else if ((ev.key === 'Enter' || ev.key === ' ') && study.selected >= 0) {
      ev.preventDefault();
      flyStudyRun(study.runs[study.marks[study.selected].i].index);
      return;
    } else if (ev.key === 'Escape') {
      study.selected = -1;
      $('study-tip').hidden = true;
      scheduleDraw();
      return;
    } else return;
    ev.preventDefault();
    study.selected = next;
    showStudyTip(next);
    scheduleDraw();
  });
}

async function flyStudyRun(index) {
  const id = study.id;
  $('study-note').textContent = '';
  let res;
  try {
    res = await api(`/v1/studies/${encodeURIComponent(id)}/runs/${index}/fly`, { method: 'POST', body: {} });
  } catch (e) {
    $('study-note').textContent = e.message;
    return;
  }
  if (!res.ok) {
    const e = apiError(res);
    $('study-note').textContent = `Could not fly run ${index}: ${e.message}${e.retryAfter ? ` Try again in ${e.retryAfter} s.` : ''}`;
    return;
  }
  probe.study.flown = { index, flightId: res.data.id };
  switchView('flights');
  // the run flies at its document's realtime factor (flat out by default): follow it live
  // from its first frame whether or not it has ended by the time the page asks
  await openFlight(res.data.id, { live: true });
  loadHistory();
}

async function onStudyCancel() {
  if (!study.id) return;
  let res;
  try {
    res = await api(`/v1/studies/${encodeURIComponent(study.id)}/cancel`, { method: 'POST', body: {} });
  } catch {
    return;
  }
  if (res.ok) {
    setStudyMeta(res.data);
    loadStudies();
  } else if (res.status !== 409) $('study-note').textContent = apiError(res).message;
}

async function onStudyDelete() {
  if (!study.id) return;
  const label = studyLabel(study.meta || { id: study.id });
  if (!window.confirm(`Delete the study ${label} and its runs? The flights it kept stay.`)) return;
  const id = study.id;
  let res;
  try {
    res = await api(`/v1/studies/${encodeURIComponent(id)}`, { method: 'DELETE' });
  } catch {
    return;
  }
  if (!res.ok && res.status !== 404) {
    $('study-note').textContent = apiError(res).message;
    return;
  }
  closeStudy();
  $('study-card').hidden = true;
  probe.study = null;
  probe.studyDeleted = id;
  $('studies-note').textContent = `Deleted the study ${label}.`;
  loadStudies();
}

function initStudies() {
  setupTabs();
  const sel = $('study-example');
  for (const ex of STUDY_EXAMPLES) sel.append(el('option', { value: ex.id, text: ex.name }));
  sel.addEventListener('change', () => {
    const ex = STUDY_EXAMPLES.find((e) => e.id === sel.value);
    if (!ex) return;
    $('study-doc').value = JSON.stringify(ex.doc, null, 1);
    $('err-study-doc').textContent = '';
    $('study-doc').removeAttribute('aria-invalid');
  });
  $('study-doc').addEventListener('input', () => {
    if (sel.value) sel.value = '';
  });
  $('study-form').addEventListener('submit', onStudySubmit);
  $('studies-refresh').addEventListener('click', () => loadStudies());
  $('study-cancel').addEventListener('click', onStudyCancel);
  $('study-delete').addEventListener('click', onStudyDelete);
  setupStudyPlot();
  probe.view = 'flights';
  const m = /^#study=([\w-]+)$/.exec(location.hash);
  if (m || location.hash === '#studies') switchView('studies');
  if (m) openStudy(m[1]);
}

// ---------------------------------------------------------------- start-up
function loadExample(id) {
  const ex = EXAMPLES.find((e) => e.id === id);
  if (!ex) return;
  $('waypoints').value = rowsText(ex.rows);
  clearErrors();
  refreshStale();
}

/** Put a map file in the box (from an example, an upload or a stored flight). */
function setWorldText(text, exampleId = '') {
  $('world').value = text;
  $('world-example').value = exampleId;
  onWorldInput();
}

function onWorldInput() {
  const w = parseWorld($('world').value);
  $('err-world').textContent = '';
  $('world').removeAttribute('aria-invalid');
  if (w.error) {
    $('world-info').textContent = 'The map file cannot be read yet.';
  } else {
    $('world-info').textContent = worldSummaryText(w.world);
  }
  probe.worldLoaded = !!w.world;
  refreshStale();
  scheduleDraw();
}

// ---------------------------------------------------------------- stored worlds
// GET/POST /v1/worlds: the picker lists the stored ones under the examples; a stored world
// is loaded into the box and sent inline like any other.
async function loadSavedWorlds() {
  let res;
  try {
    res = await api('/v1/worlds?limit=50');
  } catch {
    return;
  }
  const group = $('saved-worlds');
  if (!res.ok) {
    // an older server without stored worlds
    group.hidden = true;
    $('world-save').hidden = res.status === 404 || res.status === 405;
    return;
  }
  const items = (res.data && res.data.items) || [];
  group.replaceChildren(
    ...items.map((w) => {
      const n = w.summary && Number.isFinite(w.summary.blocks) ? ` (${w.summary.blocks} block${w.summary.blocks === 1 ? '' : 's'})` : '';
      return el('option', { value: `saved:${w.id}`, title: w.id, text: `${w.name || shortId(w.id)}${n}` });
    }),
  );
  group.hidden = !items.length;
  probe.savedWorlds = items.map((w) => w.id);
}

async function loadSavedWorld(id) {
  let res;
  try {
    res = await api(`/v1/worlds/${encodeURIComponent(id)}`);
  } catch {
    return;
  }
  if (!res.ok) {
    showError({ ...apiError(res), field: 'world' });
    return;
  }
  const w = res.data.world || {};
  setWorldText(JSON.stringify(w, null, 1), `saved:${id}`);
  $('world-route').checked = hasStartGoal(w);
  refreshStale();
}

async function onWorldSave() {
  const w = parseWorld($('world').value);
  clearErrors();
  if (w.error || !w.world) {
    showError({ field: 'world', message: w.error || 'Load or paste a world first.', local: true });
    return;
  }
  const ex = WORLD_EXAMPLES.find((e) => e.id === $('world-example').value);
  const q = ex ? `?name=${encodeURIComponent(ex.id)}` : '';
  let res;
  try {
    res = await api(`/v1/worlds${q}`, { method: 'POST', body: w.world });
  } catch {
    return;
  }
  if (!res.ok) {
    const err = apiError(res);
    // the stored document is the world itself: its fields are the world's
    if (err.field && !isWorldField(err.field)) err.field = `world.${err.field}`;
    showError(err, { worldInBox: true });
    return;
  }
  await loadSavedWorlds();
  $('world-example').value = `saved:${res.data.id}`;
  $('world-info').textContent = `Saved as ${res.data.name || shortId(res.data.id)}. ${worldSummaryText(w.world)}`;
}

function loadWorldExample(id) {
  if (id.startsWith('saved:')) {
    loadSavedWorld(id.slice(6));
    return;
  }
  const ex = WORLD_EXAMPLES.find((e) => e.id === id);
  if (!ex) {
    setWorldText('', '');
    return;
  }
  setWorldText(JSON.stringify(ex.world, null, 1), id);
  // an example world comes with a start and a goal: search the route between them
  $('world-route').checked = hasStartGoal(ex.world);
  refreshStale();
}

async function onWorldFile(ev) {
  const file = ev.target.files && ev.target.files[0];
  if (!file) return;
  try {
    const text = await file.text();
    setWorldText(text, '');
    const w = parseWorld(text);
    if (w.error) showError({ field: 'world', message: `${file.name}: ${w.error}`, local: true });
    else if (hasStartGoal(w.world) && !$('waypoints').value.trim()) $('world-route').checked = true;
  } catch (e) {
    showError({ field: 'world', message: `Could not read ${file.name}: ${e.message}`, local: true });
  } finally {
    ev.target.value = '';
  }
}

function init() {
  const wsel = $('world-example');
  for (const ex of WORLD_EXAMPLES) wsel.insertBefore(el('option', { value: ex.id, text: ex.name }), $('saved-worlds'));
  $('world-save').addEventListener('click', onWorldSave);
  loadSavedWorlds();
  wsel.addEventListener('change', () => loadWorldExample(wsel.value));
  $('world').addEventListener('input', () => {
    if (wsel.value) wsel.value = '';
    onWorldInput();
  });
  $('world-file').addEventListener('change', onWorldFile);
  $('world-clear').addEventListener('click', () => {
    setWorldText('', '');
    $('world-route').checked = false;
    refreshStale();
  });
  $('show-margin').addEventListener('change', () => scheduleDraw());
  const sel = $('example');
  for (const ex of EXAMPLES) sel.append(el('option', { value: ex.id, text: ex.name }));
  sel.addEventListener('change', () => loadExample(sel.value));
  sel.value = 'square';
  loadExample('square');

  $('setup').addEventListener('submit', onPlan);
  $('setup').addEventListener('input', refreshStale);
  $('setup').addEventListener('change', refreshStale);
  $('fly-btn').addEventListener('click', onFly);
  $('cancel-btn').addEventListener('click', onCancel);
  $('waypoints').addEventListener('change', syncFormFromEditor);
  $('waypoints').addEventListener('input', () => {
    if (sel.value) sel.value = '';
  });
  $('waypoints').addEventListener('keydown', (ev) => {
    if (ev.key === 'Enter' && (ev.ctrlKey || ev.metaKey)) {
      ev.preventDefault();
      onPlan();
    }
  });
  for (const id of Object.values(FIELD_CONTROLS)) {
    $(id).addEventListener('input', () => {
      $(id).removeAttribute('aria-invalid');
      $('err-' + id).textContent = '';
    });
  }
  $('refresh-btn').addEventListener('click', () => loadHistory());
  $('more-btn').addEventListener('click', () => loadHistory(true));
  $('compare-btn').addEventListener('click', onCompare);
  $('import-file').addEventListener('change', onImportFile);
  $('import-label').addEventListener('pointerenter', updateImportHint);
  $('import-label').addEventListener('focusin', updateImportHint);
  $('banner-retry').addEventListener('click', () => {
    stopHealthTimers();
    checkHealth();
  });
  $('scrub').addEventListener('input', (ev) => {
    state.cursorT = Number(ev.target.value);
    $('scrub-out').textContent = `t = ${fmt(state.cursorT)} s`;
    scheduleDraw();
  });
  buildRotors();
  setupIso();
  const ro = new ResizeObserver(() => scheduleDraw());
  for (const c of document.querySelectorAll('canvas')) ro.observe(c);
  window.addEventListener('online', () => !state.online && checkHealth());
  startHeartbeat();
  detectFeatures();
  loadHistory();
  initStudies();
  const m = /^#flight=([\w-]+)$/.exec(location.hash);
  if (m) openFlight(m[1]);
  scheduleDraw();
}

init();

// quadflight dashboard: the flight history, opening a stored flight, comparing two, and
// importing a recording.

import { $, el, errorNorm, flightLabel, fmt, fmtTime, idCode, nameOf, shortId, sourceBadge, sourceOf, tagsOf } from './format.js';
import { ROTOR_MAX_DEFAULT, on, probe, scheduleDraw, state } from './state.js';
import { api, apiError, apiToken, goOffline } from './api.js';
import { refreshStale } from './plan.js';
import { worldView } from './world-doc.js';
import { fillCompareFigures, fillReportTable, statusBadge, verdictOf } from './report.js';
import { follow, leaveFlight, newFlight } from './flight.js';
import { COLORS, Track } from './plots.js';

// ---------------------------------------------------------------- history
export async function loadHistory(append = false) {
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

export function renderHistory() {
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

export function updateCompareButton() {
  const n = state.selected.size;
  $('compare-btn').disabled = n !== 2;
  $('hist-note').textContent = n === 2 ? 'Two flights selected: press Compare selected.' : n > 2 ? `${n} selected: tick exactly two to compare.` : 'Newest first. Tick two flights to compare them.';
}

/** Show a stored flight: replay a finished one, follow a queued or running one live (or,
 * with `live`, one just started, however quickly it ends). */
export async function openFlight(id, { live = false } = {}) {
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
      ? el('p', { class: 'muted plan-intro' }, `Showing recorded flight `, nameOf(f) ? [el('strong', { text: nameOf(f) }), ' '] : null, idCode(id, null), ' ', sourceBadge('recorded'), ` (${f.status}): a real vehicle's log, imported against its plan. The plan's desired trajectory is drawn in blue and the logged positions in red; the waypoints of the plan are marked. Press Plan to plan the editor's path instead.`)
      : el('p', { class: 'muted plan-intro' }, `Showing stored flight `, nameOf(f) ? [el('strong', { text: nameOf(f) }), ' '] : null, idCode(id, null), ` (${f.status}). Its desired trajectory is drawn in blue; the waypoints it was given are marked. Press Plan to plan the editor's path instead.`),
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

export /** What a compared flight's top views draw of its world: the blocks and bounds, start and
 * goal, and where it collided; no route or margin (those belong to a plan on show). */
function compareWorld(f) {
  const req = (f && f.request) || {};
  const v = worldView(req.world && typeof req.world === 'object' ? req.world : null);
  if (!v) return null;
  v.margin = 0;
  v.route = [];
  v.routeWaypoints = [];
  const c = f.report && f.report.collision;
  if (c && Array.isArray(c.point)) v.collision = c.point;
  v.doc = JSON.stringify(req.world);
  return v;
}

/** Fetch and show the two paths' figures (GET /v1/flights/{a}/compare?with={b}); a stale
 * answer (another pair compared since) is dropped. */
async function showCompareFigures(a, b, seq) {
  const box = $('compare-figures-box');
  const note = $('compare-figures-note');
  box.dataset.state = 'loading';
  $('compare-figures').replaceChildren();
  note.textContent = 'Comparing the two paths…';
  probe.compareFigures = null;
  let res;
  try {
    res = await api(`/v1/flights/${encodeURIComponent(a)}/compare?${new URLSearchParams({ with: b })}`);
  } catch {
    return;
  }
  if (seq !== onCompare.seq) return;
  if (!res.ok) {
    const e = apiError(res);
    box.dataset.state = 'error';
    note.textContent = `The paths could not be compared: ${e.message}`;
    probe.compareFigures = { error: { status: e.status, code: e.code, field: e.field, message: e.message } };
    return;
  }
  fillCompareFigures($('compare-figures'), res.data);
  note.textContent = '';
  box.dataset.state = 'ready';
  probe.compareFigures = res.data;
}

async function onCompare() {
  const ids = [...state.selected];
  if (ids.length !== 2) return;
  const seq = (onCompare.seq = (onCompare.seq || 0) + 1);
  const box = $('compare');
  box.hidden = false;
  box.dataset.ready = 'false';
  const figures = showCompareFigures(ids[0], ids[1], seq);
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
    // the flight's own document, for the world it flew in (the history lists no documents)
    let world = null;
    try {
      const fres = await api(`/v1/flights/${encodeURIComponent(ids[i])}`);
      if (fres.ok) world = compareWorld(fres.data);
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
    items.push({ label: `${'AB'[i]} ${flightLabel(ids[i], nameOf(meta))}`, title: ids[i], source: sourceOf(meta), color: colors[i], report: meta.report, status: meta.status, error: meta.error || meta.status, actual, desired, err, world });
  }
  await figures;
  if (seq !== onCompare.seq) return;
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
export function importTarget() {
  const fl = state.flight;
  if (fl) return { key: 'flight_id', id: fl.id, text: `the plan of flight ${flightLabel(fl.id, fl.name)}` };
  if (state.plan && state.plan.id && !state.planStale) return { key: 'plan_id', id: state.plan.id, text: `the plan ${shortId(state.plan.id)}` };
  return null;
}

export function updateImportHint() {
  const t = importTarget();
  $('import-label').title = t ? `Import a real vehicle's log (CSV with a header row, or JSON columns) flown against ${t.text}` : 'Show a flight or a plan first: a recording is imported against its plan';
}

/** POST a log file to /v1/recordings against the plan on show; open the flight it makes. */
export async function onImportFile(ev) {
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

export function initHistory() {
  $('refresh-btn').addEventListener('click', () => loadHistory());
  $('more-btn').addEventListener('click', () => loadHistory(true));
  $('compare-btn').addEventListener('click', onCompare);
  $('import-file').addEventListener('change', onImportFile);
  $('import-label').addEventListener('pointerenter', updateImportHint);
  $('import-label').addEventListener('focusin', updateImportHint);
  on('flights-changed', () => loadHistory());
  on('online', () => loadHistory());
}

// quadflight dashboard: a flight's verdict and its report table (flight view and compare).

import { $, el, flightLabel, fmtSmall, sourceBadge } from './format.js';

// ---------------------------------------------------------------- verdict
// The one-word answer to "did it fly the trajectory?", and the colour it is shown in:
// good (green) only for a flight the server judged `tracked`; warn (amber) for one that ran
// to its end without tracking; bad (red) for one that ended early; cancelled (grey).
// A server that does not send `tracked` gets the older rule: completed is good.
export const BAD_OUTCOMES = new Set(['diverged', 'lost_control', 'collided', 'left_bounds', 'timeout']);

export function outcomeText(r) {
  const detail = r.divergence || r.reason;
  const word = String(r.outcome).replace(/_/g, ' ');
  return detail ? `${word} (${String(detail).replace(/_/g, ' ')})` : word;
}

export function verdictOf(status, report) {
  const r = report;
  if (status === 'queued' || status === 'running') return { kind: 'pending', text: '—' };
  if (status === 'cancelled' || (r && r.outcome === 'cancelled')) return { kind: 'cancelled', text: 'cancelled' };
  if (!r || !r.outcome) return status === 'failed' ? { kind: 'bad', text: 'failed' } : { kind: 'pending', text: '—' };
  if (BAD_OUTCOMES.has(r.outcome)) return { kind: 'bad', text: outcomeText(r) };
  if (r.outcome === 'completed' || r.outcome === 'landed') {
    const o = r.outcome;
    if (r.tracked === true) return { kind: 'good', text: `${o} · tracked` };
    if (r.tracked === false) return { kind: 'warn', text: `${o} · not tracked` };
    return { kind: 'good', text: o };
  }
  return { kind: 'warn', text: outcomeText(r) }; // an outcome this page does not know yet
}

export function statusBadge(status, report, done = true) {
  const v = done ? verdictOf(status, report) : { kind: 'pending' };
  const cls = v.kind === 'pending' ? `st-${status}` : `v-${v.kind}`;
  return el('span', { class: `badge ${cls}`, text: status });
}

// ---------------------------------------------------------------- report table
export const REPORT_COLS = [
  ['Outcome', null], // the verdict, in its colour
  ['Distance (m)', (r) => fmtSmall(r.distance_flown_m)],
  ['Planned distance (m)', (r) => fmtSmall(r.planned_distance_m)],
  ['Time (s)', (r) => fmtSmall(r.flight_time_s)],
  ['Velocity (m/s)', (r) => fmtSmall(r.average_speed_mps)],
  ['RMS error (m)', (r) => fmtSmall(r.position_rms_error_m, 3)],
  ['Max error (m)', (r) => fmtSmall(r.position_max_error_m, 3)],
  ['Waypoint miss (m)', (r) => fmtSmall(r.waypoint_max_miss_m, 3)],
  ['Final error (m)', (r) => fmtSmall(r.final_position_error_m, 3)],
  ['Saturated (%)', (r) => fmtSmall((r.saturated_fraction ?? NaN) * 100, 1)],
  ['Envelope excess (m)', (r) => fmtSmall(r.envelope_excess_m, 3)],
  ['Max speed (m/s)', (r) => fmtSmall(r.max_speed_mps)],
  ['Max tilt (°)', (r) => fmtSmall(r.max_tilt_deg, 1)],
  ['Peak thrust (N)', (r) => fmtSmall(r.peak_thrust_n, 3)],
  ['Feasible plan', (r) => (r.plan_feasible == null ? '—' : r.plan_feasible ? 'yes' : 'no')],
];

// Shown when a world was used: the server then reports contact and clearance.
export const WORLD_COLS = [
  ['Collided', (r) => (r.collided ? `yes${r.collision && Number.isFinite(r.collision.time_s) ? ` at t = ${fmtSmall(r.collision.time_s)} s${r.collision.block != null ? `, block ${r.collision.block}` : ''}` : ''}` : 'no'), (r) => (r.collided ? 'bad' : null)],
  ['Min clearance (m)', (r) => fmtSmall(r.min_clearance_m, 3)],
  ['Stopped at goal', (r) => (r.stopped_at_goal ? 'yes' : 'no')],
];

export const usedWorld = (r) => !!r && (typeof r.min_clearance_m === 'number' || r.collided === true || (r.collision != null && typeof r.collision === 'object'));

export function fillReportTable(table, rows) {
  const cols = rows.some((row) => usedWorld(row.report)) ? REPORT_COLS.concat(WORLD_COLS) : REPORT_COLS;
  const head = el('thead', {}, el('tr', {}, el('th', { scope: 'col', text: 'Flight' }), cols.map(([h]) => el('th', { scope: 'col', text: h }))));
  // the heading row is for screen readers: on screen each cell carries its column's name
  // (data-col) and a row wraps onto as many lines as the width needs (style.css)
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
          if (!f) return el('td', { class: `outcome v-${v.kind}`, 'data-col': h, text: v.text });
          const bad = cls && cls(r);
          return el('td', { class: `num${bad ? ` v-${bad}` : ''}`, 'data-col': h, text: f(r) });
        }),
      );
    }),
  );
  table.replaceChildren(head, body);
}

export function renderReport(fl) {
  fillReportTable($('report-table'), [{ label: flightLabel(fl.id, fl.name), title: fl.id, source: fl.source, status: fl.status, report: fl.report, error: fl.error || `flight ${fl.status}` }]);
  $('report').hidden = false;
}

// ---------------------------------------------------------------- A against B
// The figures of GET /v1/flights/{a}/compare?with={b}: the distance between the two paths
// (RMS and max, in all and per axis) over their common span, and the delay that best lines
// B up with A beside the RMS that would be left after it.
const signed = (v, digits) => (typeof v === 'number' && Number.isFinite(v) && v > 0 ? `+${fmtSmall(v, digits)}` : fmtSmall(v, digits));

/** What a delay means in words: B at t − d matches A at t, so d > 0 is B running ahead. */
export function delayText(d) {
  if (typeof d !== 'number' || !Number.isFinite(d)) return '—';
  if (d === 0) return '0 s (no shift aligns them better)';
  return `${signed(d, 3)} s (B ${d > 0 ? 'ahead of' : 'behind'} A by ${fmtSmall(Math.abs(d), 3)} s)`;
}

export function fillCompareFigures(table, c) {
  const ax = c.per_axis || {};
  const cell = (figure, text, extra = {}) => el('td', { class: 'num', 'data-figure': figure, ...extra, text });
  const head = el('thead', {}, el('tr', {}, el('th', { scope: 'col', text: 'A − B' }), ['Distance', 'x', 'y', 'z'].map((h) => el('th', { scope: 'col', class: 'num', text: h }))));
  const body = el(
    'tbody',
    {},
    el('tr', {}, el('th', { scope: 'row', text: 'RMS (m)' }), cell('position_rms_m', fmtSmall(c.position_rms_m, 3)), ['x', 'y', 'z'].map((k) => cell(`${k}.rms_m`, fmtSmall(ax[k] && ax[k].rms_m, 3)))),
    el('tr', {}, el('th', { scope: 'row', text: 'Max (m)' }), cell('position_max_m', `${fmtSmall(c.position_max_m, 3)} at t = ${fmtSmall(c.max_at_s, 2)} s`), ['x', 'y', 'z'].map((k) => cell(`${k}.max_m`, fmtSmall(ax[k] && ax[k].max_m, 3)))),
    el('tr', {}, el('th', { scope: 'row', text: 'Best delay' }), cell('delay_s', delayText(c.delay_s), { colspan: '4', class: 'wide' })),
    el('tr', {}, el('th', { scope: 'row', text: 'RMS after delay (m)' }), cell('rms_after_delay_m', fmtSmall(c.rms_after_delay_m, 3), { colspan: '4', class: 'wide' })),
  );
  const span = Array.isArray(c.span_s) ? c.span_s : [];
  const caption = el('caption', { text: `Over the common span t = ${fmtSmall(span[0], 2)}–${fmtSmall(span[1], 2)} s: ${c.samples} samples every ${fmtSmall((c.grid_step_s || 0) * 1000, 0)} ms, at zero shift; the delay is searched within ±${fmtSmall(c.max_delay_s, 1)} s and only reported.` });
  table.replaceChildren(caption, head, body);
}

// Browser test of the quadflight dashboard (node --test dashboard.test.mjs).
//
// Needs QUADFLIGHT_URL (run.sh sets it, starting a server if none is given) and Debian's
// /usr/bin/chromium. The tests run in order on one page, like a person would use it.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync, existsSync, mkdtempSync, rmSync, openSync, closeSync, readFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { spawn } from 'node:child_process';
import { createServer } from 'node:net';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const BASE = (process.env.QUADFLIGHT_URL || '').replace(/\/$/, '');
if (!BASE) throw new Error('set QUADFLIGHT_URL, e.g. http://127.0.0.1:8080 (run.sh does)');
const HERE = dirname(fileURLToPath(import.meta.url));
const ART = join(HERE, 'artifacts');
mkdirSync(ART, { recursive: true });

let browser;
let page;
const problems = [];
let allow4xx = false; // true while the test submits bad input on purpose
const expected4xx = [];

before(async () => {
  browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update', '--no-first-run'],
  });
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  page = await context.newPage();
  page.on('console', (msg) => {
    if (msg.type() !== 'error') return;
    const text = msg.text();
    const url = msg.location()?.url || '';
    if (allow4xx && /^Failed to load resource: the server responded with a status of 4\d\d/.test(text) && url.startsWith(`${BASE}/v1/`)) {
      expected4xx.push(`${text} (${url})`);
      return;
    }
    problems.push(`console error: ${text} ${url}`);
  });
  page.on('pageerror', (err) => problems.push(`page error: ${err.message}`));
  page.on('requestfailed', (req) => problems.push(`request failed: ${req.method()} ${req.url()} ${req.failure()?.errorText}`));
  page.on('response', (resp) => {
    const s = resp.status();
    if (s >= 500) problems.push(`HTTP ${s}: ${resp.request().method()} ${resp.url()}`);
    else if (s >= 400 && !allow4xx) problems.push(`unexpected HTTP ${s}: ${resp.request().method()} ${resp.url()}`);
  });
  await page.goto(`${BASE}/`, { waitUntil: 'load' });
});

after(async () => {
  if (browser) await browser.close();
});

const probe = () => page.evaluate(() => ({ ...window.__quadflight }));

// What the dashboard shows of an id: its last 8 hex digits (a UUID v7 begins with its time).
const short = (id) => `…${id.replace(/-/g, '').slice(-8)}`;

/** How many pixels of a canvas are within `tol` of an RGB colour. */
function countColor(pg, id, rgb, tol = 40) {
  return pg.evaluate(
    ([id, rgb, tol]) => {
      const c = document.getElementById(id);
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) {
        if (d[i + 3] > 200 && Math.abs(d[i] - rgb[0]) + Math.abs(d[i + 1] - rgb[1]) + Math.abs(d[i + 2] - rgb[2]) < tol) n++;
      }
      return n;
    },
    [id, rgb, tol],
  );
}
const ERROR_RGB = [0x0b, 0x6e, 0x69];
const A_RGB = [0xe6, 0x61, 0x00];
const B_RGB = [0x5e, 0x3c, 0x99];

/** The computed text colour of the first element matching a selector. */
const colorOf = (sel) => page.$eval(sel, (e) => getComputedStyle(e).color);
const GREEN = 'rgb(29, 122, 58)';
const AMBER = 'rgb(154, 103, 0)';
const RED = 'rgb(180, 35, 24)';
const GREY = 'rgb(93, 104, 120)';

async function telemetryOf(id) {
  const r = await fetch(`${BASE}/v1/flights/${encodeURIComponent(id)}/telemetry`);
  assert.equal(r.status, 200);
  return (await r.json()).frames;
}

/** Move the time cursor to about t and return the frame the page shows then. */
async function scrubTo(t, frames) {
  const v = await page.evaluate((t) => {
    const s = document.getElementById('scrub');
    s.value = String(t);
    s.dispatchEvent(new Event('input', { bubbles: true }));
    return Number(s.value);
  }, t);
  // the page redraws on the next animation frame; read it after that one has run
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  let f = frames[0];
  for (const fr of frames) if (fr.t <= v) f = fr;
  return f;
}

const errOf = (f) => Math.hypot(f.position[0] - f.desired.position[0], f.position[1] - f.desired.position[1], f.position[2] - f.desired.position[2]);

async function waitProbe(fn, arg, timeout = 30000) {
  await page.waitForFunction(fn, arg, { timeout, polling: 100 });
}

async function selectExample(id) {
  await page.selectOption('#example', id);
}

test('the page loads with the editor, six panels and the vehicle state', { timeout: 30000 }, async () => {
  assert.match(await page.title(), /quadflight/);
  assert.ok((await page.inputValue('#waypoints')).trim().split('\n').length >= 2, 'an example is preloaded');
  assert.equal(await page.locator('.panels canvas').count(), 7, 'six panels and the tracking-error strip');
  assert.equal(await page.locator('#c-err').isVisible(), true);
  assert.equal(await page.locator('#rotor-bars .rotor').count(), 4);
  for (const id of ['waypoints', 'degree', 'continuity', 'k_t', 'time_scale', 'realtime_factor']) {
    const label = await page.locator(`label[for="${id}"]`).count();
    assert.equal(label, 1, `#${id} has a label`);
  }
  await waitProbe(() => window.__quadflight && window.__quadflight.draws > 0);
  assert.equal(await page.locator('#banner').isVisible(), false, 'no offline banner');
  // the history table has loaded (empty or not)
  await page.waitForFunction(() => !document.querySelector('#history-body').textContent.includes('Loading'));
  // what a first-time user sees, at both widths
  await page.screenshot({ path: join(ART, 'first-visit-1280x800.png') });
  const phone = await page.context().newPage();
  await phone.setViewportSize({ width: 375, height: 800 });
  phone.on('pageerror', (err) => problems.push(`page error (375 px page): ${err.message}`));
  phone.on('console', (msg) => msg.type() === 'error' && problems.push(`console error (375 px page): ${msg.text()}`));
  await phone.goto(`${BASE}/`, { waitUntil: 'load' });
  await phone.waitForFunction(() => window.__quadflight && window.__quadflight.draws > 0);
  await phone.screenshot({ path: join(ART, 'first-visit-375x800.png') });
  await phone.close();
});

test('Plan shows the planned path and its summary before flying', { timeout: 30000 }, async () => {
  await selectExample('square');
  await page.fill('#realtime_factor', '2');
  await page.click('#plan-btn');
  await page.waitForSelector('#plan-summary[data-ready="true"]', { timeout: 15000 });
  const text = await page.textContent('#plan-summary');
  assert.match(text, /6 of 6/, 'kept waypoints count');
  assert.match(text, /Feasible/);
  assert.match(text, /peak thrust [\d.]+ N of [\d.]+ N max/);
  assert.match(text, /Segment times \(s\): 1: [\d.]+ · 2: /);
  assert.match(text, /Envelope excess/);
  assert.ok(await page.locator('#plan-summary .bar .fill').isVisible(), 'thrust bar drawn');
  const p = await probe();
  assert.ok(p.planId, 'plan id exposed');
  assert.equal(p.flightId, null);
});

test('the grid example shows removed waypoints', { timeout: 30000 }, async () => {
  await selectExample('grid');
  await page.click('#plan-btn');
  await page.waitForFunction(() => /Removed \d+/.test(document.querySelector('#plan-summary').textContent), null, { timeout: 15000 });
  const text = await page.textContent('#plan-summary .removed');
  assert.match(text, /redundant/);
});

let flownId;

test('Fly follows the paced flight live and ends with the report row', { timeout: 90000 }, async () => {
  await selectExample('square');
  await page.fill('#realtime_factor', '2');
  await page.click('#fly-btn');
  await waitProbe(() => window.__quadflight.flightId && window.__quadflight.mode === 'live', null, 15000);
  flownId = (await probe()).flightId;
  // frames drawn while the flight is still running (paced, so this is live)
  await waitProbe(() => window.__quadflight.framesDrawn > 50 && window.__quadflight.status === 'running' && !window.__quadflight.done, null, 30000);
  const a = (await probe()).framesDrawn;
  await page.waitForTimeout(700);
  const mid = await probe();
  assert.ok(mid.framesDrawn > a || mid.done, `frames keep arriving (${a} -> ${mid.framesDrawn})`);
  assert.match(await page.textContent('#flight-status'), /running|completed/);
  if (!(await probe()).done) assert.match(await page.textContent('#flight-status'), /Live: /);
  assert.match(await page.textContent('#flight-status'), new RegExp(short(flownId)), 'the status names the flight by its distinguishing digits');
  assert.match(await page.textContent('#ro-err'), /^\d+\.\d (mm|cm)$/, 'a small error in mm or cm');
  assert.ok((await countColor(page, 'c-err', ERROR_RGB)) > 50, 'the tracking error is drawn while flying');
  assert.notEqual(await page.textContent('#ro-roll'), '—', 'attitude readout filled');
  assert.notEqual(await page.textContent('#rotor-bars .rotor .rv'), '—', 'rotor speed shown');
  await page.screenshot({ path: join(ART, 'dashboard-1280x800-live.png') });
  await waitProbe(() => window.__quadflight.done, null, 60000);
  await page.waitForSelector('#report:not([hidden]) #report-table tbody tr', { timeout: 5000 });
  const head = await page.textContent('#report-table thead');
  for (const col of ['Distance (m)', 'Planned distance (m)', 'Time (s)', 'Velocity (m/s)', 'RMS error (m)']) assert.ok(head.includes(col), col);
  const row = await page.textContent('#report-table tbody tr');
  assert.match(row, /completed/);
  const done = await probe();
  assert.equal(done.status, 'completed');
  assert.ok(done.framesDrawn > 300, `a ~11 s flight at 100 Hz has many frames (${done.framesDrawn})`);
  const status = await page.textContent('#flight-status');
  assert.doesNotMatch(status, /Live/, `the status stops saying Live once the flight has ended: ${status}`);
  assert.match(status, /Finished: /);
  // colour by the verdict: this server may or may not send `tracked`
  const rep = (await (await fetch(`${BASE}/v1/flights/${flownId}`)).json()).report;
  const want = rep.tracked === false ? AMBER : GREEN;
  assert.equal(await colorOf('#report-table tbody td.outcome'), want, `report outcome colour (tracked: ${rep.tracked})`);
  assert.equal(await page.locator('#scrub').isEnabled(), true, 'time cursor enabled afterwards');
});

test('the 3-D view rotates with the arrow keys', { timeout: 15000 }, async () => {
  const before = await page.evaluate(() => window.__quadflight.draws);
  await page.focus('#c-iso');
  await page.keyboard.press('ArrowLeft');
  await page.keyboard.press('ArrowUp');
  await waitProbe((n) => window.__quadflight.draws > n, before, 5000);
  const label = await page.evaluate(() => document.activeElement.id);
  assert.equal(label, 'c-iso');
  await page.keyboard.press('Home');
});

test('the flight is in the history and replays from it', { timeout: 60000 }, async () => {
  await page.click('#refresh-btn');
  const row = page.locator(`#history-body tr[data-id="${flownId}"]`);
  await row.waitFor({ timeout: 10000 });
  assert.match(await row.textContent(), /completed/);
  const first = await page.locator('#history-body tr').first().getAttribute('data-id');
  assert.equal(first, flownId, 'newest first');
  // plan something else so the replay visibly replaces it
  await selectExample('hop');
  await page.click('#plan-btn');
  await page.waitForFunction(() => window.__quadflight.flightId === null);
  await row.locator('button.open-btn').click();
  await waitProbe((id) => window.__quadflight.flightId === id && window.__quadflight.mode === 'replay' && window.__quadflight.done, flownId, 30000);
  const p = await probe();
  assert.ok(p.framesDrawn > 300, `replayed frames drawn (${p.framesDrawn})`);
  assert.match(await page.textContent('#flight-status'), /Replay of/);
  assert.match(await page.textContent('#report-table tbody tr'), /completed/);
  await page.waitForTimeout(100);
  assert.ok((await countColor(page, 'c-err', ERROR_RGB)) > 100, 'the tracking error is drawn on replay');
  // the error readout at a chosen instant is the distance between the frame's two positions
  const frames = await telemetryOf(flownId);
  const worst = frames.reduce((a, f) => (errOf(f) > errOf(a) ? f : a), frames[0]);
  const shown = await scrubTo(worst.t, frames);
  const e = errOf(shown);
  const expect = e >= 1 ? `${e.toFixed(2)} m` : e >= 0.01 ? `${(e * 100).toFixed(1)} cm` : `${(e * 1000).toFixed(1)} mm`;
  assert.equal(await page.textContent('#ro-err'), expect, `error readout at t = ${shown.t}`);
});

test('the time cursor resets when a live flight starts', { timeout: 60000 }, async () => {
  // the replay above left the cursor at its worst instant
  assert.match(await page.textContent('#scrub-out'), /^t = [\d.]+ s$/);
  assert.notEqual((await probe()).cursorT, null);
  await selectExample('hop');
  await page.fill('#realtime_factor', '1');
  await page.click('#fly-btn');
  await waitProbe((id) => window.__quadflight.flightId && window.__quadflight.flightId !== id && window.__quadflight.mode === 'live' && window.__quadflight.framesDrawn > 0 && !window.__quadflight.done, flownId, 20000);
  assert.equal(await page.textContent('#scrub-out'), '—', 'the old instant is no longer shown');
  assert.equal(await page.locator('#scrub').isDisabled(), true, 'no cursor while live');
  assert.equal((await probe()).cursorT, null);
  // the readouts follow the live flight's newest frame, not the old cursor's instant
  const shown = await page.evaluate(() => window.__quadflight.framesDrawn);
  await waitProbe((n) => window.__quadflight.framesDrawn > n || window.__quadflight.done, shown, 10000);
  await waitProbe(() => window.__quadflight.done, null, 30000);
  assert.match(await page.textContent('#scrub-out'), /^t = [\d.]+ s$/, 'the cursor comes back at the end');
});

test('two flights compare side by side', { timeout: 60000 }, async () => {
  await selectExample('hop');
  await page.fill('#realtime_factor', '0');
  await page.click('#fly-btn');
  await waitProbe((id) => window.__quadflight.flightId && window.__quadflight.flightId !== id && window.__quadflight.done, flownId, 30000);
  const second = (await probe()).flightId;
  await page.click('#refresh-btn');
  await page.locator(`#history-body tr[data-id="${second}"]`).waitFor();
  await page.waitForFunction((id) => {
    const r = document.querySelector(`#history-body tr[data-id="${id}"]`);
    return r && /completed/.test(r.textContent);
  }, second);
  await page.check(`#history-body tr[data-id="${flownId}"] input[type=checkbox]`);
  await page.check(`#history-body tr[data-id="${second}"] input[type=checkbox]`);
  assert.equal(await page.locator('#compare-btn').isEnabled(), true);
  await page.click('#compare-btn');
  await page.waitForSelector('#compare[data-ready="true"]', { timeout: 15000 });
  assert.equal(await page.locator('#compare-table tbody tr').count(), 2);
  const titles = await page.$$eval('#compare-table tbody th[scope=row]', (ths) => ths.map((th) => th.title));
  assert.deepEqual(new Set(titles), new Set([flownId, second]), 'rows A and B are the two selected flights');
  const caps = await page.textContent('#compare .compare-panels');
  assert.notEqual(short(flownId), short(second), 'the shown parts of the two ids differ');
  assert.ok(caps.includes(short(flownId)) && caps.includes(short(second)), `both paths drawn, captioned by id: ${caps}`);
  const labels = await page.$$eval('#compare-table tbody th[scope=row]', (ths) => ths.map((th) => th.textContent));
  assert.equal(new Set(labels).size, 2, `the two compared rows are labelled apart: ${labels}`);
  const shownIds = await page.$$eval('#history-body code.id', (cs) => cs.map((c) => c.textContent));
  assert.equal(new Set(shownIds).size, shownIds.length, `every history row shows a different id: ${shownIds}`);
  assert.ok((await countColor(page, 'c-cmp-err', A_RGB)) > 30 && (await countColor(page, 'c-cmp-err', B_RGB)) > 30, 'both errors drawn in the comparison');
  // the two paths against each other: the figures of GET /v1/flights/{A}/compare?with={B}
  const api = await shownCompareFigures([flownId, second]);
  assert.ok(api.position_rms_m > 0.01, `two different paths differ: ${JSON.stringify(api)}`);
  assert.match(await page.textContent('#compare-figures td[data-figure="delay_s"]'), /^(0 s \(no shift|[+-][\d.e-]+ s \(B (ahead of|behind) A by )/);
  await page.locator('#compare-figures').scrollIntoViewIfNeeded();
  await page.screenshot({ path: join(ART, 'dashboard-compare-figures.png') });
});

/** The compare view's figures table, checked against the route's own answer for the pair
 * (A the first of `ids` ticked); returns that answer. */
async function shownCompareFigures(ids) {
  await page.waitForSelector('#compare-figures-box[data-state="ready"]', { timeout: 15000 });
  const shown = (await probe()).compareFigures;
  assert.ok(shown && !shown.error, `the figures loaded: ${JSON.stringify(shown)}`);
  assert.deepEqual(new Set([shown.flight_id, shown.with]), new Set(ids), 'the two compared flights');
  const r = await fetch(`${BASE}/v1/flights/${encodeURIComponent(shown.flight_id)}/compare?with=${encodeURIComponent(shown.with)}`);
  assert.equal(r.status, 200);
  const api = await r.json();
  const cells = await page.$$eval('#compare-figures td[data-figure]', (tds) => Object.fromEntries(tds.map((td) => [td.dataset.figure, td.textContent])));
  const figures = {
    position_rms_m: api.position_rms_m,
    position_max_m: api.position_max_m,
    rms_after_delay_m: api.rms_after_delay_m,
    ...Object.fromEntries(['x', 'y', 'z'].flatMap((k) => [[`${k}.rms_m`, api.per_axis[k].rms_m], [`${k}.max_m`, api.per_axis[k].max_m]])),
  };
  for (const [key, want] of Object.entries(figures)) {
    assert.ok(key in cells, `${key} shown: ${JSON.stringify(cells)}`);
    const got = parseFloat(cells[key]);
    assert.ok(Math.abs(got - want) <= 5e-4 + 1e-3 * want, `${key}: shown "${cells[key]}", answered ${want}`);
  }
  assert.match(cells.position_max_m, new RegExp(`at t = ${api.max_at_s.toFixed(2).replace('.', '\\.')} s$`), 'the time of the largest distance');
  const delay = cells.delay_s;
  if (api.delay_s === 0) assert.match(delay, /^0 s/);
  else assert.ok(Math.abs(parseFloat(delay) - api.delay_s) <= 5e-4 && delay.includes(api.delay_s > 0 ? 'B ahead of A' : 'B behind A'), `delay shown "${delay}", answered ${api.delay_s}`);
  assert.match(await page.textContent('#compare-figures caption'), new RegExp(`${api.samples} samples every 10 ms`));
  return api;
}

// ---------------------------------------------------------------- recorded flights
// A real vehicle's log, imported with POST /v1/recordings, is a flight like any other of
// source `recorded`. The simulated square's own CSV telemetry stands in for a log here.
const DESIRED_RGB = [0x1f, 0x5f, 0xbf];
const ACTUAL_RGB = [0xd6, 0x27, 0x28];
let recordedId;

async function csvOf(id) {
  const r = await fetch(`${BASE}/v1/flights/${encodeURIComponent(id)}/telemetry?format=csv`);
  assert.equal(r.status, 200);
  assert.match(r.headers.get('content-type') || '', /csv/);
  return r.text();
}

async function importCsv(query, csv) {
  const r = await fetch(`${BASE}/v1/recordings?${new URLSearchParams(query)}`, { method: 'POST', headers: { 'Content-Type': 'text/csv' }, body: csv });
  const body = await r.json();
  return { status: r.status, body };
}

test('a recorded flight is listed with its badge and replays desired against actual', { timeout: 60000 }, async () => {
  const csv = await csvOf(flownId);
  const { status, body: rec } = await importCsv({ flight_id: flownId }, csv);
  assert.equal(status, 201, JSON.stringify(rec));
  assert.equal(rec.source, 'recorded');
  assert.equal(rec.status, 'completed');
  assert.equal(typeof rec.align_offset_s, 'number');
  recordedId = rec.id;
  const sim = await (await fetch(`${BASE}/v1/flights/${flownId}`)).json();
  assert.equal(sim.source, 'simulated');
  // the log is the simulated flight's own: the same path, so the same error
  assert.ok(Math.abs(rec.report.position_rms_error_m - sim.report.position_rms_error_m) < 1e-3, `RMS ${rec.report.position_rms_error_m} vs ${sim.report.position_rms_error_m}`);

  await page.click('#refresh-btn');
  const row = page.locator(`#history-body tr[data-id="${recordedId}"]`);
  await row.waitFor({ timeout: 10000 });
  assert.equal(await page.locator('#history-body tr').first().getAttribute('data-id'), recordedId, 'newest first');
  assert.equal(await row.getAttribute('data-source'), 'recorded');
  assert.equal((await row.locator('td.who .badge.src-recorded').textContent()).trim(), 'recorded', 'the recorded badge next to the id');
  assert.match(await row.textContent(), /completed/);
  const simRow = page.locator(`#history-body tr[data-id="${flownId}"]`);
  assert.equal(await simRow.getAttribute('data-source'), 'simulated');
  assert.equal(await simRow.locator('.src-recorded').count(), 0, 'no badge on a simulated flight');
  assert.match(await row.locator('button.open-btn').getAttribute('aria-label'), /recorded/);

  await row.locator('button.open-btn').click();
  await waitProbe((id) => window.__quadflight.flightId === id && window.__quadflight.mode === 'replay' && window.__quadflight.done, recordedId, 30000);
  const p = await probe();
  assert.equal(p.source, 'recorded');
  assert.equal(p.status, 'completed');
  const frames = await telemetryOf(recordedId);
  assert.equal(p.framesDrawn, frames.length, 'every recorded frame is drawn');
  assert.ok(frames.length > 300, `a recorded ~11 s flight has many frames (${frames.length})`);
  assert.equal(await page.locator('#flight-status .src-recorded').count(), 1, 'the status says recorded');
  assert.match(await page.textContent('#plan-summary'), /Showing recorded flight/);
  assert.match(await page.textContent('#report-table tbody tr'), /completed/);
  assert.equal(await page.locator('#report-table tbody th .src-recorded').count(), 1);
  await page.waitForTimeout(100);
  for (const c of ['c-xy', 'c-xz', 'c-pos']) {
    assert.ok((await countColor(page, c, DESIRED_RGB)) > 50, `${c}: desired (blue) drawn`);
    assert.ok((await countColor(page, c, ACTUAL_RGB)) > 50, `${c}: actual (red) drawn`);
  }
  assert.ok((await countColor(page, 'c-err', ERROR_RGB)) > 100, 'the tracking error is drawn');
  const worst = frames.reduce((a, f) => (errOf(f) > errOf(a) ? f : a), frames[0]);
  const shown = await scrubTo(worst.t, frames);
  const e = errOf(shown);
  const expect = e >= 1 ? `${e.toFixed(2)} m` : e >= 0.01 ? `${(e * 100).toFixed(1)} cm` : `${(e * 1000).toFixed(1)} mm`;
  assert.equal(await page.textContent('#ro-err'), expect, `error readout of the recorded flight at t = ${shown.t}`);
  await page.evaluate(() => document.querySelector('#flight-h').scrollIntoView({ block: 'start' }));
  await page.screenshot({ path: join(ART, 'dashboard-recorded.png') });
});

test('a recorded flight compares side by side with the simulated flight of its plan', { timeout: 60000 }, async () => {
  for (const cb of await page.$$('#history-body input[type=checkbox]:checked')) await cb.uncheck();
  assert.equal(await page.locator('#compare-btn').isEnabled(), false);
  await page.check(`#history-body tr[data-id="${flownId}"] input[type=checkbox]`);
  await page.check(`#history-body tr[data-id="${recordedId}"] input[type=checkbox]`);
  await page.click('#compare-btn');
  await waitProbe((ids) => {
    const c = window.__quadflight.compare;
    return c && c.length === 2 && ids.every((id) => c.some((x) => x.id === id)) && document.querySelector('#compare').dataset.ready === 'true';
  }, [flownId, recordedId], 15000);
  const cmp = (await probe()).compare;
  const bySource = Object.fromEntries(cmp.map((c) => [c.source, c]));
  assert.equal(bySource.recorded.id, recordedId);
  assert.equal(bySource.simulated.id, flownId);
  assert.ok(cmp.every((c) => c.frames > 300), `both telemetries loaded (${cmp.map((c) => c.frames)})`);
  assert.equal(await page.locator('#compare-table tbody tr').count(), 2);
  const recRow = page.locator(`#compare-table tbody th[title="${recordedId}"]`);
  assert.equal(await recRow.locator('.src-recorded').count(), 1, 'the recorded row is marked');
  assert.equal(await page.locator(`#compare-table tbody th[title="${flownId}"] .src-recorded`).count(), 0);
  const caps = await page.textContent('#compare .compare-panels');
  assert.ok(caps.includes(short(flownId)) && caps.includes(short(recordedId)), `both captioned: ${caps}`);
  assert.equal(await page.locator('#compare .compare-panels figcaption .src-recorded').count(), 1, 'the recorded one is captioned recorded');
  // the same log: the same RMS error in both rows
  const rms = await page.$$eval('#compare-table tbody tr', (rs) => rs.map((r) => r.querySelector('td[data-col="RMS error (m)"]').textContent));
  assert.equal(rms[0], rms[1], `RMS ${rms}`);
  for (const c of ['c-cmp-a', 'c-cmp-b']) {
    assert.ok((await countColor(page, c, DESIRED_RGB)) > 30, `${c}: desired drawn`);
    assert.ok((await countColor(page, c, ACTUAL_RGB)) > 30, `${c}: actual drawn`);
  }
  // B is drawn over A and the two errors coincide: B shows, and between them there is a curve
  const a = await countColor(page, 'c-cmp-err', A_RGB);
  const b = await countColor(page, 'c-cmp-err', B_RGB);
  assert.ok(b > 30 && a + b > 60, `errors drawn in the comparison (A ${a}, B ${b})`);
  // the same positions at the same times: nothing between the paths, and no delay
  const api = await shownCompareFigures([flownId, recordedId]);
  assert.ok(api.position_max_m < 1e-9 && api.delay_s === 0, JSON.stringify(api));
  assert.equal(await page.textContent('#compare-figures td[data-figure="position_rms_m"]'), '0.000');
  await page.locator('#compare').scrollIntoViewIfNeeded();
  await page.screenshot({ path: join(ART, 'dashboard-compare-recorded.png') });
  for (const cb of await page.$$('#history-body input[type=checkbox]:checked')) await cb.uncheck();
});

test('two flights that cannot be compared say why in the compare view', { timeout: 60000 }, async () => {
  // a flight 5 ms long: fewer than two 10 ms samples in common with any other
  const r = await fetch(`${BASE}/v1/flights`, { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify({ waypoints: [[0, 0, 1], [1, 0, 1]], sim: { realtime_factor: 0, max_time_s: 0.005 } }) });
  assert.equal(r.status, 202);
  const blip = (await r.json()).id;
  await page.click('#refresh-btn');
  await page.waitForFunction((id) => {
    const row = document.querySelector(`#history-body tr[data-id="${id}"]`);
    return row && !row.querySelector('input[type=checkbox]').disabled;
  }, blip, { timeout: 20000 });
  for (const cb of await page.$$('#history-body input[type=checkbox]:checked')) await cb.uncheck();
  await page.check(`#history-body tr[data-id="${flownId}"] input[type=checkbox]`);
  await page.check(`#history-body tr[data-id="${blip}"] input[type=checkbox]`);
  allow4xx = true;
  try {
    await page.click('#compare-btn');
    await page.waitForSelector('#compare-figures-box[data-state="error"]', { timeout: 15000 });
  } finally {
    allow4xx = false;
  }
  const err = (await probe()).compareFigures.error;
  assert.deepEqual([err.status, err.code, err.field], [422, 'invalid_combination', 'with']);
  const note = await page.textContent('#compare-figures-note');
  assert.match(note, /^The paths could not be compared: .*no common span/);
  assert.ok(note.includes(flownId) && note.includes(blip), `both flights named: ${note}`);
  assert.equal(await page.locator('#compare-figures td').count(), 0, 'no figures from another pair are left');
  // the side-by-side view still shows both flights
  await page.waitForSelector('#compare[data-ready="true"]', { timeout: 15000 });
  const titles = await page.$$eval('#compare-table tbody th[scope=row]', (ths) => ths.map((th) => th.title));
  assert.deepEqual(new Set(titles), new Set([flownId, blip]));
  for (const cb of await page.$$('#history-body input[type=checkbox]:checked')) await cb.uncheck();
  assert.equal((await fetch(`${BASE}/v1/flights/${blip}`, { method: 'DELETE' })).status, 204);
  await page.click('#refresh-btn');
  await page.locator(`#history-body tr[data-id="${blip}"]`).waitFor({ state: 'detached' });
});

test('Import recording uploads a CSV against the flight on show, and shows a bad one\'s error', { timeout: 60000 }, async () => {
  // the simulated square on show: its plan is the one the log is read against
  await page.locator(`#history-body tr[data-id="${flownId}"] button.open-btn`).click();
  await waitProbe((id) => window.__quadflight.flightId === id && window.__quadflight.done, flownId, 30000);
  const csv = await csvOf(flownId);
  const sent = [];
  const onReq = (req) => req.method() === 'POST' && new URL(req.url()).pathname === '/v1/recordings' && sent.push({ url: new URL(req.url()), type: req.headers()['content-type'] });
  page.on('request', onReq);
  try {
    await page.setInputFiles('#import-file', { name: 'square-log.csv', mimeType: 'text/csv', buffer: Buffer.from(csv) });
    await waitProbe((id) => window.__quadflight.lastImport && window.__quadflight.flightId === window.__quadflight.lastImport.id && window.__quadflight.done, null, 30000);
    assert.equal(sent.length, 1);
    assert.equal(sent[0].url.searchParams.get('flight_id'), flownId, 'read against the plan of the flight on show');
    assert.match(sent[0].type, /^text\/csv/);
    const p = await probe();
    assert.equal(p.lastImport.source, 'recorded');
    assert.equal(p.source, 'recorded', 'the imported flight is opened');
    assert.ok(p.framesDrawn > 300);
    assert.match(await page.textContent('#hist-note'), /Imported square-log\.csv as recorded flight/);
    await page.locator(`#history-body tr[data-id="${p.lastImport.id}"] .src-recorded`).waitFor({ timeout: 10000 });
    assert.equal(await page.textContent('#err-general'), '');

    // a bad log: 422 naming the row and column, shown in the error strip
    allow4xx = true;
    await page.setInputFiles('#import-file', { name: 'bad.csv', mimeType: 'text/csv', buffer: Buffer.from('t,x,y,z\n0,0,0,1\n0.1,0,zero,1\n') });
    await page.waitForFunction(() => /failed/.test(document.querySelector('#err-general').textContent), null, { timeout: 15000 });
    const msg = await page.textContent('#err-general');
    assert.match(msg, /^Import recording \(bad\.csv\) failed: rows\[1\]\.y: /);
    assert.equal(await page.locator('#err-general').isVisible(), true);
    const e = (await probe()).lastImportError;
    assert.equal(e.status, 422);
    assert.equal(e.field, 'rows[1].y');
    // a log without z
    await page.setInputFiles('#import-file', { name: 'noz.csv', mimeType: 'text/csv', buffer: Buffer.from('t,x,y\n0,0,0\n0.1,0,0\n') });
    await page.waitForFunction(() => /noz\.csv\) failed: z: /.test(document.querySelector('#err-general').textContent), null, { timeout: 15000 });
    assert.equal((await probe()).lastImportError.field, 'z');
  } finally {
    allow4xx = false;
    page.off('request', onReq);
  }
  assert.equal(sent.length, 3);
  await page.screenshot({ path: join(ART, 'dashboard-import-error.png') });
  // the next good action clears the strip (Plan clears errors)
  await selectExample('hop');
  await page.click('#plan-btn');
  await page.waitForSelector('#plan-summary[data-ready="true"][data-stale="false"]', { timeout: 15000 });
  assert.equal(await page.textContent('#err-general'), '');
});

test('bad input is shown next to the field it concerns', { timeout: 30000 }, async () => {
  allow4xx = true;
  try {
    await selectExample('square');
    // API: degree 4 -> 422 planner.degree
    await page.fill('#degree', '4');
    await page.click('#plan-btn');
    await page.waitForFunction(() => document.querySelector('#err-degree').textContent.trim() !== '', null, { timeout: 10000 });
    assert.match(await page.textContent('#err-degree'), /odd/);
    assert.equal(await page.getAttribute('#degree', 'aria-invalid'), 'true');
    const sameField = await page.evaluate(() => document.querySelector('#err-degree').closest('.field') === document.querySelector('#degree').closest('.field'));
    assert.ok(sameField, 'the message sits in the degree control’s own field');
    assert.equal(await page.locator('#err-degree').isVisible(), true);
    await page.fill('#degree', '5');
    assert.equal(await page.textContent('#err-degree'), '', 'editing clears it');

    // editor: a malformed row is caught before sending
    await page.fill('#waypoints', '0 0 0\n1 x 2\n2 2 2');
    await page.click('#plan-btn');
    await page.waitForFunction(() => document.querySelector('#err-waypoints').textContent.includes('Line 2'));
    assert.equal(await page.getAttribute('#waypoints', 'aria-invalid'), 'true');

    // API: a row with two numbers -> 422 waypoints[1], mapped back to its line
    await page.fill('#waypoints', '# comment line\n0 0 0\n1 2\n2 2 2');
    await page.click('#plan-btn');
    await page.waitForFunction(() => document.querySelector('#err-waypoints').textContent.includes('waypoint 1'), null, { timeout: 10000 });
    assert.match(await page.textContent('#err-waypoints'), /Line 3 \(waypoint 1\).*2 numbers/);

    // API: realtime factor out of range on Fly -> sim.realtime_factor
    await selectExample('hop');
    await page.fill('#realtime_factor', '-1');
    await page.click('#fly-btn');
    await page.waitForFunction(() => document.querySelector('#err-realtime_factor').textContent.trim() !== '', null, { timeout: 10000 });
    assert.match(await page.textContent('#err-realtime_factor'), />= 0/);
    await page.fill('#realtime_factor', '1');
  } finally {
    allow4xx = false;
  }
  assert.ok(expected4xx.length >= 1, 'the browser saw the expected 422 answers');
});

test('a plan error is shown inside the Plan card, which stops saying press Plan', { timeout: 30000 }, async () => {
  // a first visit: the card holds its "press Plan" intro until Plan is pressed
  const p2 = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  try {
    await p2.goto(`${BASE}/`, { waitUntil: 'load' });
    await p2.waitForFunction(() => window.__quadflight && window.__quadflight.draws > 0);
    assert.match(await p2.textContent('#plan-card'), /press Plan/i);
    await p2.fill('#degree', '4');
    await p2.click('#plan-btn');
    await p2.waitForSelector('#plan-card #plan-summary #plan-error', { timeout: 10000 });
    const text = await p2.textContent('#plan-error');
    assert.match(text, /^Not planned: planner\.degree: .*odd/, text);
    assert.doesNotMatch(await p2.textContent('#plan-card'), /press Plan/i, 'the card no longer says press Plan');
    assert.equal(await p2.textContent('#err-general'), '', 'nothing below the Fly button');
    assert.match(await p2.textContent('#err-degree'), /odd/, 'the field keeps its own message');
    // where the eye is: in view without scrolling, inside the card
    await p2.evaluate(() => window.scrollTo(0, 0));
    const box = await p2.locator('#plan-error').boundingBox();
    const card = await p2.locator('#plan-card').boundingBox();
    assert.ok(box && box.y >= 0 && box.y + box.height <= 800, `the error is in view (${JSON.stringify(box)})`);
    assert.ok(box.x >= card.x && box.y >= card.y && box.x + box.width <= card.x + card.width + 0.5 && box.y + box.height <= card.y + card.height + 0.5, 'inside the Plan card');
    await p2.screenshot({ path: join(ART, 'dashboard-plan-error.png') });
    // a local error (a bad row) is said there too, and planning again clears it
    await p2.fill('#degree', '5');
    await p2.fill('#waypoints', '0 0 0\n1 x 2');
    await p2.click('#plan-btn');
    await p2.waitForFunction(() => /Line 2/.test(document.querySelector('#plan-error')?.textContent || ''), null, { timeout: 5000 });
    await p2.fill('#waypoints', '0 0 0\n1 0 1');
    await p2.click('#plan-btn');
    await p2.waitForSelector('#plan-summary[data-ready="true"]', { timeout: 15000 });
    assert.equal(await p2.locator('#plan-error').count(), 0, 'a plan replaces the error');
  } finally {
    await p2.close();
  }
});

test('a plan shown after a form error is marked stale until the next Plan', { timeout: 30000 }, async () => {
  await selectExample('hop');
  await page.fill('#degree', '5');
  await page.click('#plan-btn');
  await page.waitForSelector('#plan-summary[data-ready="true"][data-stale="false"]', { timeout: 15000 });
  assert.equal(await page.locator('#stale-note').isVisible(), false);
  allow4xx = true;
  try {
    await page.fill('#degree', '4');
    await page.click('#plan-btn');
    await page.waitForFunction(() => document.querySelector('#err-degree').textContent.trim() !== '', null, { timeout: 10000 });
  } finally {
    allow4xx = false;
  }
  assert.equal(await page.getAttribute('#plan-summary', 'data-stale'), 'true');
  assert.equal(await page.locator('#stale-note').isVisible(), true);
  assert.match(await page.textContent('#stale-note'), /stale: the form changed or has an error/i);
  assert.match(await page.textContent('#plan-summary #plan-error'), /planner\.degree/, 'the error is said in the card, above the stale plan');
  assert.doesNotMatch(await page.textContent('#stale-note'), /press Plan/i);
  const opacity = await page.$eval('#plan-summary .stats', (e) => Number(getComputedStyle(e).opacity));
  assert.ok(opacity < 0.6, `the stale plan is greyed (opacity ${opacity})`);
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: join(ART, 'dashboard-stale-plan.png') });
  // putting the form back does not vouch for the plan: it stays stale until Plan answers
  await page.fill('#degree', '5');
  assert.equal(await page.getAttribute('#plan-summary', 'data-stale'), 'true');
  await page.click('#plan-btn');
  await page.waitForSelector('#plan-summary[data-stale="false"]', { timeout: 15000 });
  assert.equal(await page.locator('#stale-note').count() === 0 || !(await page.locator('#stale-note').isVisible()), true);
  // a change to the form marks it too, and changing it back clears that
  await page.fill('#k_t', '0.7');
  assert.equal(await page.getAttribute('#plan-summary', 'data-stale'), 'true');
  await page.fill('#k_t', '0.6');
  assert.equal(await page.getAttribute('#plan-summary', 'data-stale'), 'false');
});

// The report's own example of a crash (k_t 5 on a climbing square): planned Not feasible.
const CRASH = '[[0,0,1],[2,0,1],[2,2,1],[2,2,3],[0,2,3],[0,0,3]]';
let crashId;

test('flying a plan marked Not feasible asks first', { timeout: 90000 }, async () => {
  await page.fill('#waypoints', CRASH);
  await page.fill('#k_t', '5');
  await page.fill('#realtime_factor', '0');
  await page.click('#plan-btn');
  await page.waitForSelector('#plan-summary[data-ready="true"][data-stale="false"]', { timeout: 15000 });
  assert.match(await page.textContent('#plan-summary .thrust-label'), /Not feasible/);
  const before = (await probe()).flightId;
  const posts = [];
  const onReq = (req) => req.method() === 'POST' && /\/v1\/flights$/.test(req.url()) && posts.push(req.postDataJSON());
  page.on('request', onReq);
  try {
    // declined: nothing is flown, and the form says so
    let asked = '';
    page.once('dialog', (d) => {
      asked = d.message();
      d.dismiss();
    });
    await page.click('#fly-btn');
    await page.waitForFunction(() => /Not flown/.test(document.querySelector('#err-general').textContent), null, { timeout: 10000 });
    assert.match(asked, /Not feasible.*Fly it anyway\?/s);
    assert.equal(posts.length, 0, 'no flight submitted after No');
    assert.equal((await probe()).flightId, before);
    // accepted: it flies
    page.once('dialog', (d) => d.accept());
    await page.click('#fly-btn');
    await waitProbe((id) => window.__quadflight.flightId && window.__quadflight.flightId !== id && window.__quadflight.done, before, 60000);
    assert.equal(posts.length, 1);
    assert.equal('name' in posts[0], false, 'no name is sent when the name field is empty');
  } finally {
    page.off('request', onReq);
  }
  crashId = (await probe()).flightId;
  // errors of metres read in metres, wherever the cursor is
  const frames = await telemetryOf(crashId);
  const big = frames.find((f) => errOf(f) > 1.5);
  assert.ok(big, 'this flight has errors over 1 m');
  const shown = await scrubTo(big.t, frames);
  assert.ok(errOf(shown) >= 1, `scrubbed to an error over 1 m (${errOf(shown)})`);
  assert.equal(await page.textContent('#ro-err'), `${errOf(shown).toFixed(2)} m`);
  await page.evaluate(() => document.querySelector('#flight-h').scrollIntoView({ block: 'start' }));
  await page.waitForTimeout(100);
  await page.screenshot({ path: join(ART, 'dashboard-crash.png') });
  // the verdict of this server, coloured by the rule
  const r = (await (await fetch(`${BASE}/v1/flights/${crashId}`)).json()).report;
  const want = r.outcome !== 'completed' ? RED : r.tracked === false ? AMBER : GREEN;
  assert.equal(await colorOf('#report-table tbody td.outcome'), want, `outcome ${r.outcome}, tracked ${r.tracked}`);
  await page.fill('#k_t', '0.6');
});

test('the history colours each flight by its verdict and shows names and tags', { timeout: 30000 }, async () => {
  // flights as a server with verdicts, names and tags lists them, made from a real one
  await page.route(/\/v1\/flights\?/, async (route) => {
    const resp = await route.fetch();
    const body = await resp.json();
    const base = body.items.find((f) => f.id === flownId);
    const fake = (n, report, extra = {}) => ({ ...base, id: base.id.slice(0, -12) + String(n).padStart(12, '0'), report: report && { ...base.report, ...report }, ...extra });
    body.items = [
      fake(1, { outcome: 'completed', tracked: true }, { name: 'tracked square', tags: ['fig4', 'demo'] }),
      fake(2, { outcome: 'completed', tracked: false }, { name: 'sloppy square' }),
      fake(3, { outcome: 'lost_control', reason: 'flipped', tracked: false }),
      fake(4, { outcome: 'diverged', divergence: 'speed' }),
      fake(5, { outcome: 'collided', tracked: false }),
      fake(6, { outcome: 'cancelled' }, { status: 'cancelled' }),
      // an older server's report has no `tracked` (undefined keys leave the JSON)
      fake(7, { outcome: 'completed', tracked: undefined }),
      ...body.items,
    ];
    await route.fulfill({ response: resp, json: body });
  });
  try {
    await page.click('#refresh-btn');
    await page.locator('#history-body tr[data-id$="000000000007"]').waitFor({ timeout: 10000 });
    const row = (n) => `#history-body tr[data-id$="${String(n).padStart(12, '0')}"]`;
    const cases = [
      [1, 'good', GREEN, /completed · tracked/],
      [2, 'warn', AMBER, /completed · not tracked/],
      [3, 'bad', RED, /lost control \(flipped\)/],
      [4, 'bad', RED, /diverged \(speed\)/],
      [5, 'bad', RED, /collided/],
      [6, 'cancelled', GREY, /cancelled/],
      [7, 'good', GREEN, /^completed$/], // no `tracked`: an older server, the older rule
    ];
    for (const [n, kind, color, text] of cases) {
      assert.equal(await page.getAttribute(row(n), 'data-verdict'), kind, `row ${n}`);
      assert.match((await page.textContent(`${row(n)} td.outcome`)).trim(), text, `row ${n} text`);
      assert.equal(await colorOf(`${row(n)} td.outcome`), color, `row ${n} colour`);
    }
    assert.match(await page.textContent(row(1)), /tracked square/);
    assert.deepEqual(await page.$$eval(`${row(1)} .tag`, (ts) => ts.map((t) => t.textContent)), ['fig4', 'demo']);
    assert.match(await page.textContent(row(2)), /sloppy square/);
    // their ids differ in the last digits only, and that is what is shown
    const ids = await page.$$eval('#history-body code.id', (cs) => cs.map((c) => c.textContent));
    assert.equal(new Set(ids).size, ids.length, `distinct ids shown: ${ids}`);
    await page.screenshot({ path: join(ART, 'dashboard-history-verdicts.png'), fullPage: true });
  } finally {
    await page.unroute(/\/v1\/flights\?/);
  }
  await page.click('#refresh-btn');
  await page.waitForFunction(() => !document.querySelector('#history-body tr[data-id$="000000000007"]'));
});

test('the Fly form offers a name only to a server that takes one, and sends it when filled', { timeout: 60000 }, async () => {
  const spec = await (await fetch(`${BASE}/openapi.json`)).json();
  const served = !!spec.components.schemas.FlightDocument.properties.name;
  assert.equal(await page.locator('#name-field').isVisible(), served, `name field shown iff the server lists it (${served})`);
  // a page whose server (as far as it knows) takes names
  const p3 = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  const errs = [];
  p3.on('pageerror', (e) => errs.push(e.message));
  try {
    await p3.route('**/openapi.json', async (route) => {
      const resp = await route.fetch();
      const doc = await resp.json();
      doc.components.schemas.FlightDocument.properties.name = { type: 'string', maxLength: 80 };
      await route.fulfill({ response: resp, json: doc });
    });
    let sent = null;
    await p3.route(/\/v1\/flights$/, async (route) => {
      if (route.request().method() !== 'POST') return route.continue();
      sent = route.request().postDataJSON();
      if (served) return route.continue();
      const { name: _, ...doc } = sent; // this server does not take it yet
      return route.continue({ postData: JSON.stringify(doc) });
    });
    await p3.goto(`${BASE}/`, { waitUntil: 'load' });
    await p3.locator('#name-field').waitFor({ state: 'visible', timeout: 10000 });
    assert.equal(await p3.getAttribute('#flight_name', 'maxlength'), '80');
    await p3.selectOption('#example', 'hop');
    await p3.fill('#realtime_factor', '0');
    await p3.fill('#flight_name', '  quick hop  ');
    await p3.click('#fly-btn');
    await p3.waitForFunction(() => window.__quadflight.flightId && window.__quadflight.done, null, { timeout: 30000 });
    assert.equal(sent && sent.name, 'quick hop', 'the trimmed name is sent in the flight document');
    assert.match(await p3.textContent('#flight-status'), /quick hop/);
    if (!served) console.error('SKIPPED: the name is not stored: this server does not take flight names yet');
    else {
      const id = await p3.evaluate(() => window.__quadflight.flightId);
      await p3.click('#refresh-btn');
      await p3.waitForFunction((id) => /quick hop/.test(document.querySelector(`#history-body tr[data-id="${id}"]`)?.textContent || ''), id, { timeout: 10000 });
    }
  } finally {
    await p3.close();
  }
  assert.deepEqual(errs, []);
});

test('screenshots at 1280×800 and 375×800; panels stack at phone width', { timeout: 60000 }, async () => {
  // show the first flight again, so the screenshots have data in them
  await page.locator(`#history-body tr[data-id="${flownId}"] button.open-btn`).click();
  await waitProbe((id) => window.__quadflight.flightId === id && window.__quadflight.done, flownId, 30000);
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.waitForTimeout(200);
  await page.screenshot({ path: join(ART, 'dashboard-1280x800.png') });
  await page.screenshot({ path: join(ART, 'dashboard-1280x800-full.png'), fullPage: true });
  const wide = await page.evaluate(() => {
    const a = document.querySelector('#c-xy').getBoundingClientRect();
    const b = document.querySelector('#c-iso').getBoundingClientRect();
    return { sameRow: Math.abs(a.top - b.top) < 2 && b.left > a.right };
  });
  assert.ok(wide.sameRow, 'xy and 3-D panels side by side at 1280');

  await page.setViewportSize({ width: 375, height: 800 });
  await page.waitForTimeout(300);
  const narrow = await page.evaluate(() => {
    const a = document.querySelector('#c-xy').getBoundingClientRect();
    const b = document.querySelector('#c-iso').getBoundingClientRect();
    return {
      stacked: b.top >= a.bottom && Math.abs(a.left - b.left) < 2,
      overflow: document.documentElement.scrollWidth - window.innerWidth,
      panelWidth: a.width,
    };
  });
  assert.ok(narrow.stacked, 'panels stack at 375 px');
  assert.ok(narrow.overflow <= 0, `no sideways scrolling (${narrow.overflow}px too wide)`);
  assert.ok(narrow.panelWidth > 250, 'panels use the width');
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: join(ART, 'dashboard-375x800.png') });
  await page.locator('#panels').scrollIntoViewIfNeeded();
  await page.screenshot({ path: join(ART, 'dashboard-375x800-panels.png') });
  await page.screenshot({ path: join(ART, 'dashboard-375x800-full.png'), fullPage: true });
  await page.setViewportSize({ width: 1280, height: 800 });
});

// ---------------------------------------------------------------- worlds
// Obstacle maps: loaded from the embedded examples or pasted, sent inline as `world`.
const MAZE_BLOCK_RGB = [192, 192, 199]; // the maze's grey [0.55, 0.55, 0.6] at 55 % on white

/** Collect the JSON bodies POSTed to a path (regex) while fn runs. */
async function posted(re, fn) {
  const bodies = [];
  const onReq = (req) => req.method() === 'POST' && re.test(new URL(req.url()).pathname) && bodies.push(req.postDataJSON());
  page.on('request', onReq);
  try {
    await fn();
  } finally {
    page.off('request', onReq);
  }
  return bodies;
}

test('picking the maze example world and pressing Plan shows the clearance summary and the route is drawn', { timeout: 60000 }, async () => {
  // a plan without a world on show (a flight on show is drawn in its own world, here none)
  await selectExample('hop');
  await page.click('#plan-btn');
  await page.waitForFunction(() => window.__quadflight.flightId === null && window.__quadflight.world === null);
  await page.selectOption('#world-example', 'maze');
  assert.equal(await page.isChecked('#world-route'), true, 'an example world with start and goal searches the route');
  assert.match(await page.textContent('#world-info'), /4 blocks · bounds 10 × 6 × 3 m · start \(0\.7, 0\.7, 1\.2\) → goal \(9\.3, 0\.7, 1\.2\)/);
  // the world shows before planning; the stale plan has no route to draw
  await waitProbe(() => window.__quadflight.world && window.__quadflight.world.drawn.xy.blocks === 4, null, 5000);
  assert.equal((await probe()).world.routePoints, 0);
  await page.fill('#realtime_factor', '0');
  const bodies = await posted(/^\/v1\/plans$/, async () => {
    await page.click('#plan-btn');
    await page.waitForSelector('#plan-summary[data-ready="true"][data-stale="false"] #plan-clearance', { timeout: 30000 });
  });
  assert.equal(bodies.length, 1);
  assert.equal('waypoints' in bodies[0], false, 'a start/goal plan sends no waypoints');
  assert.deepEqual(bodies[0].world.goal, [9.3, 0.7, 1.2], 'the world is sent inline');
  const clearance = await page.textContent('#plan-clearance');
  assert.match(clearance, /clearance \d+\.\d\d m \(margin 0\.25 m\) · safe · \d+ repairs?/);
  assert.equal(await page.getAttribute('#plan-clearance', 'data-safe'), 'true');
  assert.notEqual(await colorOf('#plan-clearance'), RED);
  assert.match(await page.textContent('#plan-route'), /\d+ points · [\d.]+ m/);
  await page.waitForFunction(() => window.__quadflight.world && window.__quadflight.world.routePoints > 0);
  const w = (await probe()).world;
  for (const view of ['xy', 'xz', 'iso']) {
    const d = w.drawn[view];
    assert.equal(d.blocks, 4, `${view}: the four walls drawn`);
    assert.equal(d.routePoints, w.routePoints, `${view}: the whole route drawn`);
    assert.ok(d.routeWaypoints >= 2 && d.start && d.goal && d.bounds, `${view}: route waypoints, start, goal and bounds drawn`);
    assert.equal(d.margins, 0, `${view}: no margin unless asked`);
  }
  assert.ok(w.routePoints > 10, `a searched route has many points (${w.routePoints})`);
  assert.ok((await countColor(page, 'c-xy', MAZE_BLOCK_RGB, 24)) > 200, 'the walls are filled in their colour');
  await page.check('#show-margin');
  await waitProbe(() => window.__quadflight.world.drawn.xy.margins === 4 && window.__quadflight.world.drawn.iso.margins === 4, null, 5000);
  assert.equal((await probe()).world.margin, 0.25, "the plan's margin_m");
  await page.evaluate(() => document.querySelector('#plan-h').scrollIntoView({ block: 'start' }));
  await page.screenshot({ path: join(ART, 'dashboard-world-maze-plan.png') });
  await page.uncheck('#show-margin');
});

let mazeFlightId;

test('flying the maze world ends completed with collided false', { timeout: 90000 }, async () => {
  const bodies = await posted(/^\/v1\/flights$/, async () => {
    await page.click('#fly-btn');
    await waitProbe(() => window.__quadflight.flightId && window.__quadflight.mode === 'live', null, 15000);
  });
  assert.equal(bodies.length, 1);
  assert.equal('waypoints' in bodies[0], false);
  assert.equal(bodies[0].world.blocks.length, 4);
  mazeFlightId = (await probe()).flightId;
  await waitProbe(() => window.__quadflight.done, null, 60000);
  assert.equal((await probe()).status, 'completed');
  await page.waitForSelector('#report:not([hidden]) #report-table tbody tr', { timeout: 5000 });
  const head = await page.textContent('#report-table thead');
  for (const col of ['Collided', 'Min clearance (m)', 'Stopped at goal']) assert.ok(head.includes(col), col);
  const row = '#report-table tbody tr';
  assert.match(await page.textContent(`${row} td.outcome`), /completed/);
  assert.equal(await page.getAttribute(row, 'data-collided'), 'false');
  assert.equal((await page.textContent(`${row} td[data-col="Collided"]`)).trim(), 'no');
  assert.equal((await page.textContent(`${row} td[data-col="Stopped at goal"]`)).trim(), 'yes');
  const rep = (await (await fetch(`${BASE}/v1/flights/${mazeFlightId}`)).json()).report;
  assert.equal(rep.collided, false);
  assert.equal((await page.textContent(`${row} td[data-col="Min clearance (m)"]`)).trim(), rep.min_clearance_m.toFixed(3));
  const w = (await probe()).world;
  assert.equal(w.drawn.xy.blocks, 4, 'the flight is drawn in its world');
  assert.equal(w.collision, null, 'no collision marked');
  await page.evaluate(() => document.querySelector('#flight-h').scrollIntoView({ block: 'start' }));
  await page.screenshot({ path: join(ART, 'dashboard-world-maze-flown.png') });
});

test('waypoints given with a world are sent with it, and a collision is marked', { timeout: 90000 }, async () => {
  // straight through the first wall, planned with route.allow_unsafe: not safe, and it collides
  await page.uncheck('#world-route');
  await page.fill('#waypoints', '{"waypoints": [[0.7, 0.7, 1.2], [3.5, 0.7, 1.2]], "route": {"allow_unsafe": true}}');
  const plans = await posted(/^\/v1\/plans$/, async () => {
    await page.click('#plan-btn');
    await page.waitForSelector('#plan-summary[data-ready="true"][data-stale="false"] #plan-clearance', { timeout: 30000 });
  });
  assert.deepEqual(plans[0].waypoints, [[0.7, 0.7, 1.2], [3.5, 0.7, 1.2]], 'the waypoints go with the world');
  assert.equal(plans[0].world.blocks.length, 4);
  assert.equal(await page.getAttribute('#plan-clearance', 'data-safe'), 'false');
  assert.match(await page.textContent('#plan-clearance'), /NOT safe/);
  assert.equal(await colorOf('#plan-clearance'), RED, 'an unsafe plan is marked red');
  assert.equal(await page.locator('#plan-route').count(), 0, 'no route was searched');
  let asked = '';
  page.once('dialog', (d) => {
    asked = d.message();
    d.accept();
  });
  const before = (await probe()).flightId;
  await page.click('#fly-btn');
  await waitProbe((id) => window.__quadflight.flightId && window.__quadflight.flightId !== id && window.__quadflight.done, before, 60000);
  assert.match(asked, /NOT safe.*Fly it anyway\?/s);
  const row = '#report-table tbody tr';
  await page.waitForSelector(row);
  assert.match(await page.textContent(`${row} td.outcome`), /collided/);
  assert.equal(await colorOf(`${row} td.outcome`), RED);
  assert.equal(await page.getAttribute(row, 'data-collided'), 'true');
  assert.match(await page.textContent(`${row} td[data-col="Collided"]`), /^yes at t = [\d.]+ s, block 0$/);
  await waitProbe(() => window.__quadflight.world && window.__quadflight.world.drawn.xy.collision && window.__quadflight.world.drawn.iso.collision, null, 5000);
  assert.equal(await page.locator('#legend-collision').isVisible(), true);
  await page.screenshot({ path: join(ART, 'dashboard-world-collision.png') });
});

/** Whether a table fits its scrolling box (nothing cut off or scrolled away). */
const fits = (pg, id) => pg.$eval(`#${id}`, (t) => ({ table: t.scrollWidth, box: t.closest('.table-wrap').clientWidth, cells: [...t.querySelectorAll('tbody td')].every((td) => td.getBoundingClientRect().right <= t.closest('.table-wrap').getBoundingClientRect().right + 0.5) }));

test('two flights of one world compare in that world, and the report tables fit', { timeout: 60000 }, async () => {
  const collidedId = (await probe()).flightId;
  await page.click('#refresh-btn');
  for (const id of [mazeFlightId, collidedId]) await page.locator(`#history-body tr[data-id="${id}"]`).waitFor({ timeout: 10000 });
  for (const id of [...(await page.$$eval('#history-body input[type=checkbox]:checked', (cs) => cs.map((c) => c.closest('tr').dataset.id)))]) await page.uncheck(`#history-body tr[data-id="${id}"] input[type=checkbox]`);
  await page.check(`#history-body tr[data-id="${mazeFlightId}"] input[type=checkbox]`);
  await page.check(`#history-body tr[data-id="${collidedId}"] input[type=checkbox]`);
  await page.click('#compare-btn');
  await page.waitForSelector('#compare[data-ready="true"]', { timeout: 15000 });
  await waitProbe(() => window.__quadflight.compareWorld && window.__quadflight.compareWorld.overlay > 0, null, 5000);
  assert.deepEqual((await probe()).compareWorld, { overlay: 4, a: 4, b: 4 }, "the maze's four walls in each view");
  // the widest report (with the world's columns): every cell inside the card, at both widths
  for (const id of ['compare-table', 'report-table']) {
    const f = await fits(page, id);
    assert.ok(f.table <= f.box && f.cells, `${id} fits at 1280 px: ${JSON.stringify(f)}`);
  }
  for (const col of ['Collided', 'Min clearance (m)', 'Stopped at goal', 'Feasible plan']) {
    assert.equal(await page.locator(`#compare-table td[data-col="${col}"]`).count(), 2, `${col} shown for both`);
  }
  await page.locator('#compare').scrollIntoViewIfNeeded();
  await page.screenshot({ path: join(ART, 'dashboard-compare-world.png') });
  await page.setViewportSize({ width: 375, height: 800 });
  try {
    await page.waitForTimeout(200);
    for (const id of ['compare-table', 'report-table']) {
      const f = await fits(page, id);
      assert.ok(f.table <= f.box && f.cells, `${id} fits at 375 px: ${JSON.stringify(f)}`);
    }
    await page.locator('#compare-table').scrollIntoViewIfNeeded();
    await page.screenshot({ path: join(ART, 'dashboard-compare-375.png') });
  } finally {
    await page.setViewportSize({ width: 1280, height: 800 });
  }
});

test('a world saved on the server is listed in the picker and loads back', { timeout: 30000 }, async () => {
  await page.selectOption('#world-example', 'maze');
  const saved = [];
  const onResp = (r) => r.request().method() === 'POST' && new URL(r.url()).pathname === '/v1/worlds' && saved.push(r.status());
  page.on('response', onResp);
  try {
    await page.click('#world-save');
    await page.waitForFunction(() => document.querySelector('#world-example').value.startsWith('saved:'), null, { timeout: 10000 });
  } finally {
    page.off('response', onResp);
  }
  assert.deepEqual(saved, [201]);
  const value = await page.inputValue('#world-example');
  const id = value.slice('saved:'.length);
  assert.ok((await probe()).savedWorlds.includes(id), 'listed from GET /v1/worlds');
  assert.match(await page.textContent(`#saved-worlds option[value="${value}"]`), /maze \(4 blocks\)/);
  // load it back from the server
  await page.fill('#world', '');
  await page.selectOption('#world-example', value);
  await page.waitForFunction(() => document.querySelector('#world').value.includes('"blocks"'), null, { timeout: 10000 });
  const w = JSON.parse(await page.inputValue('#world'));
  assert.equal(w.blocks.length, 4);
  assert.deepEqual(w.goal, [9.3, 0.7, 1.2]);
  assert.equal(await page.isChecked('#world-route'), true);
});

test('a world whose goal is inside a block shows the no_route error naming goal', { timeout: 30000 }, async () => {
  const maze = JSON.parse(await page.evaluate(() => JSON.stringify(JSON.parse(document.querySelector('#world').value))));
  await page.fill('#waypoints', '');
  allow4xx = true;
  try {
    await page.fill('#world', JSON.stringify({ ...maze, goal: [2.15, 1, 1.2] }));
    assert.equal(await page.inputValue('#world-example'), '', 'editing the map leaves the example');
    await page.click('#plan-btn');
    await page.waitForFunction(() => document.querySelector('#err-world').textContent.trim() !== '', null, { timeout: 15000 });
    const msg = await page.textContent('#err-world');
    assert.match(msg, /No route \(goal\): goal/);
    assert.equal(await page.getAttribute('#world', 'aria-invalid'), 'true');
    assert.deepEqual({ ...(await probe()).lastError, message: undefined }, { code: 'no_route', field: 'goal', message: undefined });
    assert.equal(await page.getAttribute('#plan-summary', 'data-stale'), 'true', 'the plan on show is stale');
    // a field of the world document is named as the server names it
    const bad = { ...maze, blocks: maze.blocks.map((b, i) => (i === 1 ? { ...b, extents: [4.8, 4.5, 1.8, 6, 0, 3] } : b)) };
    await page.fill('#world', JSON.stringify(bad));
    await page.click('#plan-btn');
    await page.waitForFunction(() => /world\.blocks\[1\]\.extents/.test(document.querySelector('#err-world').textContent), null, { timeout: 15000 });
    // not JSON: caught before sending
    await page.fill('#world', '{"bounds": ');
    await page.click('#plan-btn');
    await page.waitForFunction(() => /not valid JSON/.test(document.querySelector('#err-world').textContent), null, { timeout: 5000 });
  } finally {
    allow4xx = false;
  }
  await page.click('#world-clear');
  assert.equal(await page.inputValue('#world'), '');
  assert.equal(await page.isChecked('#world-route'), false);
  await selectExample('square');
  await page.click('#plan-btn');
  await page.waitForSelector('#plan-summary[data-ready="true"][data-stale="false"]', { timeout: 15000 });
  assert.equal(await page.locator('#plan-clearance').count(), 0, 'no clearance without a world');
  assert.equal((await probe()).world, null, 'no world drawn');
});

// ---------------------------------------------------------------- a server of its own
// The outage test stops and restarts a server, so it runs one of its own (the binary
// run.sh built, QUADFLIGHT_BIN) on a port of its own, and leaves the shared one alone.

// ---------------------------------------------------------------- the flaws plots (issue 20)
const FLAWS = join(HERE, '..', '..', 'examples', 'flaws');
const SCALE_RGB = [0x0b, 0x6e, 0x69];
const BATTERY_RGB = [0xe6, 0x61, 0x00];
const WIND_RGB = [0x5e, 0x3c, 0x99];

/** Paste a flight document into the editor (its options into the form) and fly it flat out. */
async function flyDocument(doc) {
  const before = (await probe()).flightId;
  await page.fill('#waypoints', JSON.stringify(doc, null, 1));
  await page.dispatchEvent('#waypoints', 'change');
  await page.fill('#realtime_factor', '0');
  await page.click('#fly-btn');
  await waitProbe((id) => window.__quadflight.flightId && window.__quadflight.flightId !== id && window.__quadflight.done, before, 60000);
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  return probe();
}

test('s(t), the battery and the wind are plotted beside the panels only when the flight carries them', { timeout: 120000 }, async () => {
  // the report's crash at low charge with time scaling: battery and s(t), no wind
  const accept = (d) => d.accept(); // the aggressive plan may be marked Not feasible
  page.on('dialog', accept);
  try {
    const crash = JSON.parse(readFileSync(join(FLAWS, 'crash_low_battery_time_scaling.json'), 'utf8'));
    let p = await flyDocument(crash);
    const frames = await telemetryOf(p.flightId);
    assert.ok(frames.some((f) => typeof f.time_scale === 'number') && frames.some((f) => typeof f.battery_voltage_v === 'number'), 'the stored telemetry has s and the battery');
    assert.deepEqual(p.extras.shown, { scale: true, battery: true, wind: false });
    assert.ok(p.extras.points.time_scale > 50 && p.extras.points.battery > 50, `s(t) and battery points: ${JSON.stringify(p.extras.points)}`);
    assert.equal(await page.locator('#p-scale').isVisible(), true, 's(t) panel shown');
    assert.equal(await page.locator('#p-battery').isVisible(), true, 'battery panel shown');
    assert.equal(await page.locator('#p-wind').isVisible(), false, 'no wind panel without sim.wind');
    assert.ok((await countColor(page, 'c-scale', SCALE_RGB)) > 50, 's(t) drawn');
    assert.ok((await countColor(page, 'c-battery', BATTERY_RGB)) > 100, 'voltage, charge and current drawn');
    await page.evaluate(() => document.querySelector('#extras').scrollIntoView({ block: 'center' }));
    await page.screenshot({ path: join(ART, 'dashboard-flaws-battery-time-scaling.png') });

    // the gusty crosswind: the wind, and no battery or s(t)
    const wind = JSON.parse(readFileSync(join(FLAWS, 'crosswind.json'), 'utf8'));
    p = await flyDocument(wind);
    assert.deepEqual(p.extras.shown, { scale: false, battery: false, wind: true });
    assert.ok(p.extras.points.wind > 50);
    assert.equal(await page.locator('#p-wind').isVisible(), true, 'wind panel shown');
    assert.ok((await countColor(page, 'c-wind', WIND_RGB)) > 100, 'wind drawn');
  } finally {
    page.off('dialog', accept);
  }

  // a plain flight: none of them
  await page.fill('#waypoints', '');
  await selectExample('hop');
  await page.fill('#k_t', '0.6');
  const plain = await flyDocument({ waypoints: [[0, 0, 0], [0.6, 0, 0.3]] });
  assert.deepEqual(plain.extras.shown, { scale: false, battery: false, wind: false });
  assert.equal(await page.locator('#extras').isVisible(), false, 'no extra panels for a plain flight');
  assert.equal(await page.locator('.panels canvas').count(), 7, 'the six panels and the strip are as before');
});

// ---------------------------------------------------------------- studies (issue 21)
const SMALL_STUDY = {
  base: { waypoints: [[0, 0, 1], [1, 0, 1], [1, 1, 1]], sim: { settle_time_s: 0.3, noise: { position_std_m: 0.005, velocity_std_mps: 0.02 } } },
  parameters: [{ path: 'planner.k_t', values: [0.4, 0.8, 1.5] }, { path: 'sim.noise.seed', seeds: 2 }],
  design: 'grid',
  seed: 1,
  objectives: ['flight_time_s', 'position_rms_error_m'],
  keep_telemetry: 'none',
};
let studyId;
let studyRuns;

const hexRgb = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16));

/** A run's mark with no other within 12 px (two seeds of one k_t can coincide), if any. */
function loneMark(at, pick = () => true) {
  const inside = at.filter((a) => !a.gutter);
  const alone = (a) => inside.every((b) => b === a || Math.hypot(a.x - b.x, a.y - b.y) > 12);
  return inside.find((a) => pick(a) && alone(a)) || inside.find(alone) || inside[0];
}

/** The run the page picked at a mark: that one, or one drawn on top of it (within 10 px). */
function runAt(at, m, index) {
  const got = at.find((a) => a.index === index);
  assert.ok(got && Math.hypot(got.x - m.x, got.y - m.y) <= 10, `run ${index} is drawn where the pointer was (${JSON.stringify(got)} vs ${JSON.stringify(m)})`);
  return studyRuns.find((r) => r.index === index);
}

test('a study submitted in the Studies view runs to completion, its progress shown', { timeout: 120000 }, async () => {
  await page.click('#tab-studies');
  assert.equal(await page.getAttribute('#tab-studies', 'aria-selected'), 'true');
  assert.equal(await page.locator('#view-flights').isVisible(), false, 'the flight view is hidden');
  await page.waitForFunction(() => !document.querySelector('#studies-body').textContent.includes('Loading'));
  for (const id of ['study-doc', 'study-name', 'study-example']) assert.equal(await page.locator(`label[for="${id}"]`).count(), 1, `#${id} has a label`);
  // bad JSON is caught before sending
  await page.fill('#study-doc', '{"base": ');
  await page.click('#study-submit');
  await page.waitForFunction(() => /not valid JSON/.test(document.querySelector('#err-study-doc').textContent));
  assert.equal(await page.getAttribute('#study-doc', 'aria-invalid'), 'true');

  await page.fill('#study-doc', JSON.stringify(SMALL_STUDY, null, 1));
  await page.fill('#study-name', 'browser k_t check');
  await page.click('#study-submit');
  await waitProbe(() => window.__quadflight.studySubmitted && window.__quadflight.study && window.__quadflight.study.id === window.__quadflight.studySubmitted, null, 15000);
  studyId = (await probe()).studySubmitted;
  assert.equal(await page.getAttribute('#study-doc', 'aria-invalid'), null, 'the error is cleared');
  await waitProbe(() => window.__quadflight.study.done && window.__quadflight.study.status === 'completed' && window.__quadflight.study.runs === 6, null, 90000);
  const p = (await probe()).study;
  assert.equal(p.runsTotal, 6);
  assert.match(await page.textContent('#study-progress-text'), /^6 of 6 runs/);
  assert.equal(await page.getAttribute('#study-bar', 'aria-valuenow'), '6');
  assert.match(await page.textContent('#study-status'), /completed/);
  assert.equal(await page.locator('#study-cancel').isVisible(), false, 'no Cancel once finished');
  const row = page.locator(`#studies-body tr[data-id="${studyId}"]`);
  await page.waitForFunction((id) => document.querySelector(`#studies-body tr[data-id="${id}"]`)?.dataset.status === 'completed', studyId, { timeout: 10000 });
  assert.match(await row.textContent(), /browser k_t check/);
  assert.match(await row.textContent(), /6 \/ 6/);
  studyRuns = (await (await fetch(`${BASE}/v1/studies/${studyId}/runs?limit=500`)).json()).items;
  assert.equal(studyRuns.length, 6);
});

test('the study scatter has one mark per run, the front ringed and joined, outcomes coloured', { timeout: 30000 }, async () => {
  await page.evaluate(() => document.querySelector('#c-study').scrollIntoView({ block: 'center' }));
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const s = (await probe()).study;
  assert.equal(s.marks, 6, 'one mark per run');
  assert.deepEqual(s.at.map((m) => m.index).sort(), studyRuns.map((r) => r.index).sort());
  const front = (await (await fetch(`${BASE}/v1/studies/${studyId}/front`)).json()).items;
  assert.ok(front.length >= 1, 'a front');
  assert.equal(s.frontPoints, front.length);
  // each front point stands for its k_t over both seeds: those runs are ringed
  const frontKt = new Set(front.map((f) => f.parameters['planner.k_t']));
  const ringed = studyRuns.filter((r) => r.outcome === 'completed' && frontKt.has(r.parameters['planner.k_t'])).map((r) => r.index).sort();
  assert.deepEqual(s.at.filter((m) => m.front).map((m) => m.index).sort(), ringed, 'the front runs are marked');
  assert.equal(s.frontMarks, ringed.length);
  assert.ok(s.frontMarks < 6 || front.length === 3, 'the front marks are told apart from the others (or every point is on it)');
  assert.ok((await countColor(page, 'c-study', hexRgb('#1f5fbf'), 30)) > 40, 'the front drawn in its colour');
  // the outcomes: every one in the legend with its count, and drawn in its colour
  const want = {};
  for (const r of studyRuns) want[r.outcome] = (want[r.outcome] || 0) + 1;
  assert.deepEqual(s.outcomes, want);
  for (const [o, n] of Object.entries(want)) {
    const li = page.locator(`#study-legend li[data-outcome="${o}"]`);
    assert.match(await li.textContent(), new RegExp(`\\(${n}\\)`), `${o} counted in the legend`);
    assert.ok((await countColor(page, 'c-study', hexRgb(s.colors[o]), 30)) > 10, `${o} runs drawn in ${s.colors[o]}`);
  }
  if (want.completed) assert.equal(s.colors.completed, '#1d7a3a');
  // runs without a value are on the edges, not hidden
  const missing = studyRuns.filter((r) => r.outcome === 'completed' && !(r.report && typeof r.report.flight_time_s === 'number' && typeof r.report.position_rms_error_m === 'number')).length;
  assert.equal(s.gutter, missing);
  assert.equal(s.apart, studyRuns.filter((r) => r.outcome !== 'completed').length, 'runs that ended early are drawn apart');
  await page.screenshot({ path: join(ART, 'dashboard-study.png') });
});

test('hovering a run shows its parameters and objectives', { timeout: 30000 }, async () => {
  const s = (await probe()).study;
  const m = loneMark(s.at);
  await page.hover('#c-study', { position: { x: m.x, y: m.y } });
  await page.locator('#study-tip').waitFor({ state: 'visible', timeout: 5000 });
  const run = runAt(s.at, m, (await probe()).study.tip.index);
  const text = await page.textContent('#study-tip');
  assert.match(text, new RegExp(`Run ${run.index}`));
  assert.match(text, new RegExp(`planner\\.k_t = ${run.parameters['planner.k_t']}`), text);
  assert.match(text, /sim\.noise\.seed = \d+/);
  assert.match(text, /flight_time_s = [\d.]+/);
  assert.match(text, /position_rms_error_m = [\d.e-]+/);
  // two seeds of one k_t can be drawn on the same spot: the tooltip names the other run
  const twin = s.at.find((a) => !a.gutter && s.at.some((b) => b !== a && Math.abs(a.x - b.x) <= 3 && Math.abs(a.y - b.y) <= 3));
  if (twin) {
    await page.hover('#c-study', { position: { x: twin.x, y: twin.y } });
    await page.waitForFunction(() => /also here: run/.test(document.querySelector('#study-tip').textContent), null, { timeout: 5000 });
  }
  await page.mouse.move(2, 2);
  await page.locator('#study-tip').waitFor({ state: 'hidden', timeout: 5000 });
});

test('the front table sorts by a column when its heading is clicked', { timeout: 30000 }, async () => {
  const rows = await page.locator('#front-table tbody tr').count();
  assert.ok(rows >= 2, `the front has points to sort (${rows})`);
  const col = async (key) => page.$$eval(`#front-table tbody td[data-key="${key}"]`, (tds) => tds.map((td) => Number(td.dataset.v)));
  const sorted = (a, dir) => a.every((v, i) => i === 0 || (dir > 0 ? a[i - 1] <= v : a[i - 1] >= v));
  for (const key of ['o:flight_time_s', 'o:position_rms_error_m', 'p:planner.k_t']) {
    await page.click(`#front-table th[data-key="${key}"] button`);
    const up = await col(key);
    assert.ok(sorted(up, 1), `${key} ascending: ${up}`);
    assert.equal(await page.getAttribute(`#front-table th[data-key="${key}"]`, 'aria-sort'), 'ascending');
    // by keyboard too: the heading keeps the focus
    await page.keyboard.press('Enter');
    const down = await col(key);
    assert.ok(sorted(down, -1), `${key} descending: ${down}`);
    assert.deepEqual(down, up.slice().reverse());
    assert.equal(await page.getAttribute(`#front-table th[data-key="${key}"]`, 'aria-sort'), 'descending');
  }
  // sorting by flight time and by k_t give opposite orders of the runs (faster k_t, shorter flight)
  await page.click('#front-table th[data-key="o:flight_time_s"] button');
  const byTime = await page.$$eval('#front-table tbody tr', (trs) => trs.map((tr) => tr.dataset.index));
  await page.click('#front-table th[data-key="p:planner.k_t"] button');
  const byKt = await page.$$eval('#front-table tbody tr', (trs) => trs.map((tr) => tr.dataset.index));
  assert.deepEqual(byKt, byTime.slice().reverse(), 'the table was reordered');
});

/** (b − a) / (c − a) of three numbers. */
const ratio = (a, b, c) => (b - a) / (c - a);

test('the study scatter offers log axes', { timeout: 30000 }, async () => {
  await page.evaluate(() => document.querySelector('#c-study').scrollIntoView({ block: 'center' }));
  const ys = (at) => {
    const by = new Map(at.filter((m) => !m.gutter && !m.apart).map((m) => [m.index, m.y]));
    const runs = studyRuns.filter((r) => by.has(r.index) && r.report.position_rms_error_m > 0).sort((a, b) => a.report.position_rms_error_m - b.report.position_rms_error_m);
    const pick = [runs[0], runs[Math.floor(runs.length / 2)], runs[runs.length - 1]];
    return { v: pick.map((r) => r.report.position_rms_error_m), px: pick.map((r) => by.get(r.index)) };
  };
  const lin = ys((await probe()).study.at);
  assert.ok(lin.v[2] > lin.v[0], 'three runs of different errors');
  assert.ok(Math.abs(ratio(...lin.px) - ratio(...lin.v)) < 1e-6, 'linear: pixels in proportion to the values');
  await page.check('#study-logy');
  await waitProbe(() => window.__quadflight.study.log && window.__quadflight.study.log.y === true, null, 5000);
  const lg = ys((await probe()).study.at);
  const logs = lg.v.map(Math.log10);
  assert.ok(Math.abs(ratio(...lg.px) - ratio(...logs)) < 1e-6, `log: pixels in proportion to the logarithms (${ratio(...lg.px)} vs ${ratio(...logs)})`);
  if (Math.abs(ratio(...lin.v) - ratio(...logs)) > 0.01) assert.ok(Math.abs(ratio(...lg.px) - ratio(...lin.v)) > 0.005, 'the axis changed');
  await page.screenshot({ path: join(ART, 'dashboard-study-log.png') });
  await page.uncheck('#study-logy');
  await waitProbe(() => window.__quadflight.study.log.y === false, null, 5000);
});

test('small values keep their digits instead of showing as 0', { timeout: 10000 }, async () => {
  const out = await page.evaluate(async () => {
    const f = await import('/static/format.js');
    return { val: f.fmtVal(1e-15), small: f.fmtSmall(1e-15, 3), tiny: f.fmtSmall(0.0004, 3), zero: f.fmtSmall(0, 3), big: f.fmtSmall(0.0123, 3), neg: f.fmtVal(-2.5e-9) };
  });
  assert.equal(out.val, '1.00e-15');
  assert.equal(out.small, '1.0e-15');
  assert.equal(out.tiny, '4.0e-4');
  assert.equal(out.zero, '0.000', 'a true 0 stays 0');
  assert.equal(out.big, '0.012');
  assert.equal(out.neg, '-2.50e-9');
});

test('clicking a run flies it again and the flight view follows it live', { timeout: 90000 }, async () => {
  const s = (await probe()).study;
  const m = loneMark(s.at, (a) => a.front);
  await page.evaluate(() => document.querySelector('#c-study').scrollIntoView({ block: 'center' }));
  await page.click('#c-study', { position: { x: m.x, y: m.y } });
  await waitProbe(() => window.__quadflight.study && window.__quadflight.study.flown && window.__quadflight.view === 'flights', null, 15000);
  const flown = (await probe()).study.flown;
  const run = runAt(s.at, m, flown.index);
  assert.equal(await page.locator('#view-flights').isVisible(), true, 'the flight view is shown');
  assert.equal(await page.getAttribute('#tab-flights', 'aria-selected'), 'true');
  await waitProbe((id) => window.__quadflight.flightId === id && window.__quadflight.framesDrawn > 0, flown.flightId, 30000);
  const p = await probe();
  assert.equal(p.mode, 'live', 'followed live');
  const f = await (await fetch(`${BASE}/v1/flights/${flown.flightId}`)).json();
  assert.equal(f.request.planner.k_t, run.parameters['planner.k_t'], "the run's own k_t");
  await waitProbe((id) => window.__quadflight.flightId === id && window.__quadflight.done, flown.flightId, 60000);
  assert.match(await page.textContent('#flight-status'), new RegExp(short(flown.flightId)));
  // the same document, so the same flight (objectives within integration noise)
  const again = (await (await fetch(`${BASE}/v1/flights/${flown.flightId}`)).json()).report;
  assert.ok(Math.abs(again.flight_time_s - run.report.flight_time_s) < 1e-6, `flight time ${again.flight_time_s} vs ${run.report.flight_time_s}`);
});

test('a running study shows throughput and ETA, and can be cancelled and deleted', { timeout: 120000 }, async () => {
  await page.click('#tab-studies');
  await page.selectOption('#study-example', 'k_t_sweep');
  const doc = JSON.parse(await page.inputValue('#study-doc'));
  assert.equal(doc.parameters[0].path, 'planner.k_t', 'the example is examples/studies/k_t_sweep.json');
  doc.parameters[1].seeds = 100; // 800 runs: long enough to be caught running
  await page.fill('#study-doc', JSON.stringify(doc));
  await page.fill('#study-name', '');
  await page.click('#study-submit');
  await waitProbe(() => window.__quadflight.study && window.__quadflight.study.id === window.__quadflight.studySubmitted && window.__quadflight.study.status === 'running' && window.__quadflight.study.runsDone > 0 && window.__quadflight.study.progressMessages > 0, null, 60000);
  const id = (await probe()).study.id;
  const text = await page.textContent('#study-progress-text');
  assert.match(text, /^\d+ of 800 runs/);
  assert.match(text, /runs\/s/);
  assert.match(text, /ETA/);
  const now = Number(await page.getAttribute('#study-bar', 'aria-valuenow'));
  assert.ok(now > 0 && now < 800, `partial progress ${now}`);
  assert.equal((await page.textContent('#study-h')).trim(), `Study ${short(id)}`, 'an unnamed study is headed by its id');
  await waitProbe(() => window.__quadflight.study.runs > 0 && window.__quadflight.study.marks === window.__quadflight.study.runs, null, 15000);
  await page.screenshot({ path: join(ART, 'dashboard-study-running.png') });
  await page.click('#study-cancel');
  // cancelled, and the page has read the study's last state (nothing left to ask of it)
  await waitProbe(() => window.__quadflight.study.status === 'cancelled' && window.__quadflight.study.settled, null, 15000);
  assert.match(await page.textContent('#study-status'), /cancelled/);
  assert.equal(await page.locator('#study-cancel').isVisible(), false);
  let asked = '';
  page.once('dialog', (d) => {
    asked = d.message();
    d.accept();
  });
  await page.click('#study-delete');
  await waitProbe((id) => window.__quadflight.studyDeleted === id, id, 15000);
  assert.match(asked, /Delete the study/);
  await page.waitForFunction((id) => !document.querySelector(`#studies-body tr[data-id="${id}"]`), id, { timeout: 10000 });
  assert.equal(await page.locator('#study-card').isVisible(), false);
  assert.equal((await fetch(`${BASE}/v1/studies/${id}`)).status, 404, 'gone from the server');
  await page.click('#tab-flights');
});

function freePort() {
  return new Promise((resolve, reject) => {
    const srv = createServer();
    srv.once('error', reject);
    srv.listen(0, '127.0.0.1', () => {
      const { port } = srv.address();
      srv.close(() => resolve(port));
    });
  });
}

async function waitHealthy(url, child, timeout = 60000) {
  const deadline = Date.now() + timeout;
  while (Date.now() < deadline) {
    if (child.exitCode !== null) throw new Error(`the server exited (${child.exitCode}) before answering /healthz`);
    try {
      const r = await fetch(`${url}/healthz`);
      if (r.ok) return;
    } catch {
      /* not up yet */
    }
    await new Promise((r) => setTimeout(r, 200));
  }
  throw new Error(`no answer from ${url}/healthz in ${timeout} ms`);
}

function startOwnServer(bin, port, dir) {
  const log = openSync(join(dir, 'server.log'), 'a');
  const child = spawn(bin, ['serve', '--addr', `127.0.0.1:${port}`, '--database-url', `sqlite://${join(dir, 'db')}`], {
    stdio: ['ignore', log, log],
  });
  closeSync(log);
  return child;
}

function killServer(child) {
  return new Promise((resolve) => {
    if (child.exitCode !== null || child.signalCode !== null) return resolve();
    child.once('exit', () => resolve());
    child.kill('SIGKILL'); // the server goes away without a word, as in a crash
  });
}

// k_t 0.6 flies the climbing square; k_t 5 loses control within a fraction of a second, so
// its flight_time_s is the instant it was lost, not a fast flight
const EARLY_STUDY = {
  base: { waypoints: JSON.parse(CRASH), sim: { settle_time_s: 0.3 } },
  parameters: [{ path: 'planner.k_t', values: [0.6, 5] }],
  design: 'grid',
  seed: 1,
  objectives: ['flight_time_s', 'position_rms_error_m'],
  keep_telemetry: 'none',
};
let earlyStudyId;

test('runs that ended early are drawn apart from the completed ones, not as the fastest', { timeout: 90000 }, async () => {
  await page.click('#tab-studies');
  await page.fill('#study-doc', JSON.stringify(EARLY_STUDY, null, 1));
  await page.fill('#study-name', 'early ends');
  const before = (await probe()).studySubmitted || null;
  await page.click('#study-submit');
  await waitProbe((b) => window.__quadflight.studySubmitted && window.__quadflight.studySubmitted !== b && window.__quadflight.study && window.__quadflight.study.id === window.__quadflight.studySubmitted, before, 15000);
  earlyStudyId = (await probe()).studySubmitted;
  await waitProbe(() => window.__quadflight.study.done && window.__quadflight.study.runs === 2 && window.__quadflight.study.settled, null, 60000);
  const runs = (await (await fetch(`${BASE}/v1/studies/${earlyStudyId}/runs`)).json()).items;
  const early = runs.filter((r) => r.outcome !== 'completed');
  const done = runs.filter((r) => r.outcome === 'completed');
  assert.equal(early.length, 1, `k_t 5 ends early: ${runs.map((r) => r.outcome)}`);
  assert.equal(done.length, 1);
  assert.ok(early[0].report.flight_time_s < done[0].report.flight_time_s, 'by its flight_time_s the early end would look fastest');
  await page.evaluate(() => document.querySelector('#c-study').scrollIntoView({ block: 'center' }));
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const s = (await probe()).study;
  assert.equal(s.apart, 1);
  const mark = (i) => s.at.find((m) => m.index === i);
  const e = mark(early[0].index);
  const c = mark(done[0].index);
  assert.equal(e.apart, true);
  assert.ok(e.x > s.plot.r, `the early end is right of the plot (${e.x} > ${s.plot.r})`);
  assert.ok(c.x >= s.plot.l && c.x <= s.plot.r && c.y >= s.plot.t && c.y <= s.plot.b, 'the completed run is inside the plot');
  assert.match(await page.textContent('#study-legend li[data-apart]'), /1 run ended early: drawn apart/);
  await page.screenshot({ path: join(ART, 'dashboard-study-early.png') });
});

/** A page whose server lists (or not) GET /v1/studies/{id}/points and answers it with `answer`. */
async function pointsPage(listed, answer) {
  const p2 = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  await p2.route(/\/openapi\.json$/, async (route) => {
    const resp = await route.fetch();
    const doc = await resp.json();
    if (listed) doc.paths['/v1/studies/{id}/points'] = { get: { responses: { 200: { description: 'by point' } } } };
    else delete doc.paths['/v1/studies/{id}/points'];
    await route.fulfill({ response: resp, json: doc });
  });
  const asked = [];
  await p2.route(/\/v1\/studies\/[^/]+\/points$/, (route) => {
    asked.push(route.request().url());
    return route.fulfill(answer);
  });
  await p2.goto(`${BASE}/#study=${earlyStudyId}`, { waitUntil: 'load' });
  return { p2, asked };
}

test('the studies view has a table by parameter point, and says so when the server has none', { timeout: 60000 }, async () => {
  const points = {
    points: [
      { point: 0, parameters: { 'planner.k_t': 0.6 }, runs: 8, outcomes: { completed: 8 }, objectives: { flight_time_s: { mean: 9.155, sd: 1e-15, n: 8 }, position_rms_error_m: { mean: 0.0102, sd: 0.0003, n: 8 } } },
      { point: 1, parameters: { 'planner.k_t': 5 }, runs: 8, outcomes: { completed: 0, lost_control: 8 }, objectives: { flight_time_s: { mean: null, sd: null, n: 0 }, position_rms_error_m: { mean: null, sd: null, n: 0 } } },
    ],
  };
  {
    const { p2, asked } = await pointsPage(true, { json: points });
    try {
      await p2.waitForSelector('#points-wrap:not([hidden]) #points-table tbody tr[data-point="1"]', { timeout: 20000 });
      assert.ok(asked.length >= 1 && asked.every((u) => u.includes(earlyStudyId)), 'the study is asked by point');
      assert.equal(await p2.locator('#points-table tbody tr').count(), 2);
      const head = await p2.textContent('#points-table thead');
      for (const h of ['Point', 'planner.k_t', 'Runs', 'Outcomes', 'flight_time_s (mean ± sd)', 'position_rms_error_m (mean ± sd)']) assert.ok(head.includes(h), h);
      const r0 = '#points-table tbody tr[data-point="0"]';
      assert.equal(await p2.textContent(`${r0} td[data-key="outcomes"]`), '8 completed');
      assert.equal(await p2.textContent(`${r0} td[data-key="o:flight_time_s"]`), '9.155 ± 1.00e-15 (n 8)', 'a spread of 1e-15 is not shown as 0');
      assert.equal(await p2.textContent(`${r0} td[data-key="o:position_rms_error_m"]`), '0.0102 ± 0.000300 (n 8)');
      const r1 = '#points-table tbody tr[data-point="1"]';
      assert.equal(await p2.getAttribute(r1, 'data-early'), 'true');
      assert.equal(await p2.textContent(`${r1} td[data-key="outcomes"]`), '8 lost control');
      assert.equal(await p2.textContent(`${r1} td[data-key="o:flight_time_s"]`), 'no completed run');
      assert.equal(await p2.locator('#points-note').isVisible(), false);
      await p2.locator('#points-table').scrollIntoViewIfNeeded();
      await p2.screenshot({ path: join(ART, 'dashboard-study-points.png') });
    } finally {
      await p2.close();
    }
  }
  // listed, but this study has no answer: 404
  {
    const { p2 } = await pointsPage(true, { status: 404, json: { error: { code: 'not_found', message: 'no study with this id', field: 'id' } } });
    try {
      await p2.waitForSelector('#points-note:not([hidden])', { timeout: 20000 });
      assert.match(await p2.textContent('#points-note'), /No per-point answer for this study: no study with this id/);
      assert.equal(await p2.locator('#points-wrap').isVisible(), false, 'no table');
    } finally {
      await p2.close();
    }
  }
  // a server without the route: said, and not asked
  {
    const { p2, asked } = await pointsPage(false, { json: points });
    try {
      await p2.waitForSelector('#points-note:not([hidden])', { timeout: 20000 });
      assert.match(await p2.textContent('#points-note'), /does not answer a study by parameter point/);
      assert.equal(await p2.locator('#points-wrap').isVisible(), false, 'no table');
      assert.equal(asked.length, 0, 'the route is not asked for');
    } finally {
      await p2.close();
    }
  }
});

test('a server that goes away mid-flight is reported, and the page recovers when it returns', { timeout: 180000 }, async (t) => {
  const bin = process.env.QUADFLIGHT_BIN || '';
  if (!bin || !existsSync(bin)) {
    console.error(`SKIPPED: the outage test needs the server binary in QUADFLIGHT_BIN (run.sh sets it when it starts the server); got "${bin}"`);
    t.skip('no server binary to stop and restart');
    return;
  }
  const dir = mkdtempSync(join(tmpdir(), 'quadflight-outage-'));
  const port = await freePort();
  const url = `http://127.0.0.1:${port}`;
  let child = startOwnServer(bin, port, dir);
  const pageErrors = [];
  const otherConsole = [];
  const p2 = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  try {
    await waitHealthy(url, child);
    // count the intervals the page has running, to see that reconnecting leaks none
    await p2.addInitScript(() => {
      const live = new Set();
      const si = window.setInterval.bind(window);
      const ci = window.clearInterval.bind(window);
      window.setInterval = (...a) => {
        const id = si(...a);
        live.add(id);
        return id;
      };
      window.clearInterval = (id) => {
        live.delete(id);
        return ci(id);
      };
      window.__liveIntervals = () => live.size;
    });
    p2.on('pageerror', (err) => pageErrors.push(err.message));
    p2.on('console', (msg) => {
      if (msg.type() !== 'error') return;
      const text = msg.text();
      // what Chromium itself logs for requests to a server that is not there
      if (/ERR_CONNECTION_REFUSED|ERR_CONNECTION_RESET|ERR_EMPTY_RESPONSE|WebSocket connection to .* failed/.test(text)) return;
      otherConsole.push(text);
    });
    await p2.goto(`${url}/`, { waitUntil: 'load' });
    await p2.waitForFunction(() => window.__quadflight && window.__quadflight.draws > 0);
    const baseline = await p2.evaluate(() => window.__liveIntervals());

    // a paced flight, then the server dies under it
    await p2.selectOption('#example', 'square');
    await p2.fill('#realtime_factor', '1');
    await p2.click('#fly-btn');
    await p2.waitForFunction(() => window.__quadflight.mode === 'live' && window.__quadflight.framesDrawn > 20 && !window.__quadflight.done, null, { timeout: 30000 });
    const flightId = await p2.evaluate(() => window.__quadflight.flightId);
    await killServer(child);

    await p2.locator('#banner').waitFor({ state: 'visible', timeout: 20000 });
    assert.match(await p2.textContent('#banner-text'), /server is unreachable/i);
    assert.equal(await p2.textContent('#conn-text'), 'Disconnected');
    await p2.waitForFunction(() => /waiting for the server/.test(document.querySelector('#flight-status').textContent), null, { timeout: 10000 });

    // Fly while it is down: the form says why nothing happened
    await p2.click('#fly-btn');
    await p2.waitForFunction(() => /unreachable/i.test(document.querySelector('#err-general').textContent), null, { timeout: 10000 });
    assert.equal(await p2.locator('#err-general').isVisible(), true, 'the Fly error is visible');

    // several reconnect attempts, each with its countdown, and none of them throws
    await p2.waitForFunction(() => window.__quadflight.healthChecks >= 3, null, { timeout: 30000 });
    assert.deepEqual(pageErrors, [], 'no page error while reconnecting');
    const during = await p2.evaluate(() => window.__liveIntervals());
    assert.ok(during <= baseline + 1, `one countdown at a time (${during} intervals, ${baseline} before)`);
    await p2.screenshot({ path: join(ART, 'dashboard-server-gone.png') });

    // the server comes back on the same port and database; "Retry now" is not needed
    child = startOwnServer(bin, port, dir);
    await waitHealthy(url, child);
    await p2.waitForFunction(() => window.__quadflight.online === true, null, { timeout: 45000 });
    assert.equal(await p2.locator('#banner').isVisible(), false, 'the banner goes away');
    assert.match(await p2.textContent('#conn-text'), /Reconnected|Connected/);
    // the service re-runs the unfinished flight; the page follows it to its end
    await p2.waitForFunction((id) => window.__quadflight.flightId === id && window.__quadflight.done, flightId, { timeout: 60000 });
    assert.equal(await p2.evaluate(() => window.__quadflight.status), 'completed');
    assert.match(await p2.textContent('#report-table tbody tr'), /completed/);
    assert.equal(await p2.evaluate(() => window.__liveIntervals()), baseline, 'no interval left running after recovery');
    assert.deepEqual(pageErrors, [], 'no page error');
    assert.deepEqual(otherConsole, [], 'no console errors other than the refused connections');
  } finally {
    await p2.close();
    await killServer(child);
    rmSync(dir, { recursive: true, force: true });
  }
});

test('no console errors, page errors, failed requests or 5xx answers', () => {
  assert.deepEqual(problems, []);
});

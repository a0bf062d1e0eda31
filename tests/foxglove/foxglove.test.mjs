// quadflight's /foxglove endpoint against Foxglove's own protocol client
// (@foxglove/ws-protocol, CommonJS, so a default import) on the `ws` package.
//
//   QUADFLIGHT_URL=http://127.0.0.1:8080 node --test foxglove.test.mjs
//
// tests/foxglove/run.sh starts a server and sets QUADFLIGHT_URL.
import { test } from "node:test";
import assert from "node:assert/strict";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";
import Ajv2020 from "ajv/dist/2020.js";

const { FoxgloveClient } = wsProtocol;
const BASE = process.env.QUADFLIGHT_URL ?? "http://127.0.0.1:8080";
const WS_URL = BASE.replace(/^http/, "ws") + "/foxglove";
const decoder = new TextDecoder();

async function submit(doc) {
  const r = await fetch(`${BASE}/v1/flights`, {
    method: "POST",
    headers: { "content-type": "application/json" },
    body: JSON.stringify(doc),
  });
  const body = await r.json();
  assert.equal(r.status, 202, JSON.stringify(body));
  return body.id;
}

async function waitFinished(id, limitMs) {
  const t0 = Date.now();
  for (;;) {
    const r = await fetch(`${BASE}/v1/flights/${id}`);
    const body = await r.json();
    if (["completed", "failed", "cancelled"].includes(body.status)) return body;
    assert.ok(Date.now() - t0 < limitMs, `flight ${id} still ${body.status}`);
    await new Promise((res) => setTimeout(res, 50));
  }
}

test("a client without the subprotocol is refused", async () => {
  const status = await new Promise((resolve, reject) => {
    const ws = new WebSocket(WS_URL);
    ws.on("unexpected-response", (req, res) => {
      resolve(res.statusCode);
      res.resume();
      req.destroy();
    });
    ws.on("open", () => reject(new Error("connected without the subprotocol")));
    ws.on("error", () => {});
  });
  assert.equal(status, 400);
});

test("a paced flight's pose channel streams in order and matches its schema", async () => {
  const ajv = new Ajv2020({ strict: false });
  const ws = new WebSocket(WS_URL, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  const client = new FoxgloveClient({ ws });
  const events = [];
  let flightId = null;
  let poseChannel = null;
  let poseSub = null;
  let validate = null;
  const poses = [];
  // channels can be advertised before the POST that started the flight has answered
  const advertised = new Map();
  const trySubscribe = () => {
    if (flightId === null || poseChannel !== null) return;
    const ch = advertised.get(`/flights/${flightId}/pose`);
    if (!ch) return;
    assert.equal(ch.encoding, "json");
    assert.equal(ch.schemaName, "foxglove.PoseInFrame");
    assert.equal(ch.schemaEncoding, "jsonschema");
    validate = ajv.compile(JSON.parse(ch.schema));
    poseChannel = ch;
    poseSub = client.subscribe(ch.id);
  };

  const done = new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error("no unadvertise within 30 s")), 30_000);
    client.on("error", (e) => reject(e));
    client.on("serverInfo", (info) => {
      events.push("serverInfo");
      assert.equal(info.name, "quadflight");
      assert.ok(Array.isArray(info.capabilities));
    });
    client.on("status", (s) => reject(new Error(`status from the server: ${s.message}`)));
    client.on("advertise", (channels) => {
      events.push("advertise");
      for (const c of channels) advertised.set(c.topic, c);
      trySubscribe();
    });
    client.on("message", ({ subscriptionId, timestamp, data }) => {
      assert.equal(subscriptionId, poseSub);
      const payload = JSON.parse(decoder.decode(data));
      assert.ok(validate(payload), JSON.stringify(validate.errors));
      poses.push({ timestamp, payload });
    });
    client.on("unadvertise", (ids) => {
      if (poseChannel !== null && ids.includes(poseChannel.id)) {
        clearTimeout(timer);
        resolve();
      }
    });
  });

  await new Promise((resolve, reject) => {
    client.on("open", resolve);
    client.on("error", reject);
  });
  try {
    // flown at wall-clock pace: about 3 s
    flightId = await submit({
      waypoints: [
        [0, 0, 1],
        [1, 0, 1],
        [1, 1, 1.5],
      ],
      sim: { realtime_factor: 1.0, settle_time_s: 0.5 },
    });
    trySubscribe();
    await done;
  } finally {
    client.close();
  }

  assert.deepEqual(events.slice(0, 2), ["serverInfo", "advertise"]);
  assert.ok(poses.length > 150, `${poses.length} poses`);
  for (let i = 1; i < poses.length; i++) {
    assert.ok(poses[i].timestamp > poses[i - 1].timestamp, `message ${i} out of order`);
  }
  for (const { timestamp, payload } of poses) {
    const ns = BigInt(payload.timestamp.sec) * 1_000_000_000n + BigInt(payload.timestamp.nsec);
    assert.equal(ns, timestamp, "payload and message timestamps agree");
    assert.equal(payload.frame_id, "world");
  }
  const flight = await waitFinished(flightId, 10_000);
  assert.equal(flight.status, "completed");
  const tel = await (await fetch(`${BASE}/v1/flights/${flightId}/telemetry`)).json();
  const last = tel.frames[tel.frames.length - 1];
  const got = poses[poses.length - 1].payload.pose.position;
  assert.deepEqual([got.x, got.y, got.z], last.position, "the last pose is where the flight ended");
  // the first message arrived a little after the start, never before it
  const started = BigInt(Date.parse(flight.started_at)) * 1_000_000n;
  assert.ok(poses[0].timestamp + 1_000_000n >= started);
});

"""Read a flight's MCAP export back with the `mcap` package from PyPI.

    QUADFLIGHT_URL=http://127.0.0.1:8080 python3 tests/foxglove/test_mcap.py

tests/foxglove/run.sh starts a server, installs the pinned reader in a venv and runs this.
Checks schemas, channels, message counts, and the first and last pose against the
flight's JSON telemetry.
"""

import json
import os
import sys
import tempfile
import time
import unittest
import urllib.request

from mcap.reader import make_reader

BASE = os.environ.get("QUADFLIGHT_URL", "http://127.0.0.1:8080")
KINDS = {
    "pose": "foxglove.PoseInFrame",
    "tf": "foxglove.FrameTransform",
    "planned_path": "foxglove.PosesInFrame",
    "scene": "foxglove.SceneUpdate",
    "telemetry": "quadflight.Telemetry",
}


def request(method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(BASE + path, data=data, method=method)
    if data is not None:
        req.add_header("content-type", "application/json")
    with urllib.request.urlopen(req, timeout=30) as r:
        return r.status, dict(r.headers), r.read()


def get_json(path):
    return json.loads(request("GET", path)[2])


class McapExport(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        doc = {
            "waypoints": [[0, 0, 1], [1, 0, 1], [1, 1, 1.5], [0, 1, 1]],
            "sim": {"settle_time_s": 0.5},
        }
        status, _, body = request("POST", "/v1/flights", doc)
        assert status == 202, body
        cls.id = json.loads(body)["id"]
        deadline = time.time() + 60
        while True:
            cls.flight = get_json(f"/v1/flights/{cls.id}")
            if cls.flight["status"] in ("completed", "failed", "cancelled"):
                break
            assert time.time() < deadline, f"flight still {cls.flight['status']}"
            time.sleep(0.05)
        cls.frames = get_json(f"/v1/flights/{cls.id}/telemetry")["frames"]
        status, headers, cls.blob = request(
            "GET", f"/v1/flights/{cls.id}/telemetry?format=mcap"
        )
        assert status == 200
        assert headers.get("content-type") == "application/octet-stream"
        cls.dir = tempfile.TemporaryDirectory()
        cls.path = os.path.join(cls.dir.name, f"flight-{cls.id}.mcap")
        with open(cls.path, "wb") as f:
            f.write(cls.blob)

    @classmethod
    def tearDownClass(cls):
        cls.dir.cleanup()

    def messages(self):
        with open(self.path, "rb") as f:
            return list(make_reader(f).iter_messages())

    def test_flight_completed(self):
        self.assertEqual(self.flight["status"], "completed")
        self.assertEqual(self.flight["report"]["outcome"], "completed")

    def test_schemas_and_channels(self):
        with open(self.path, "rb") as f:
            summary = make_reader(f).get_summary()
        self.assertIsNotNone(summary, "the file has a summary section")
        topics = {c.topic: c for c in summary.channels.values()}
        self.assertEqual(
            set(topics), {f"/flights/{self.id}/{k}" for k in KINDS}
        )
        for kind, name in KINDS.items():
            ch = topics[f"/flights/{self.id}/{kind}"]
            self.assertEqual(ch.message_encoding, "json")
            schema = summary.schemas[ch.schema_id]
            self.assertEqual(schema.name, name)
            self.assertEqual(schema.encoding, "jsonschema")
            parsed = json.loads(schema.data)
            self.assertEqual(parsed["type"], "object")
            self.assertEqual(parsed["title"], name)

    def test_message_counts(self):
        n = len(self.frames)
        self.assertGreater(n, 100)
        counts = {}
        for _, channel, _ in self.messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        want = {"pose": n, "tf": n, "telemetry": n, "planned_path": 1, "scene": 1}
        for kind, count in want.items():
            self.assertEqual(counts[f"/flights/{self.id}/{kind}"], count, kind)
        with open(self.path, "rb") as f:
            stats = make_reader(f).get_summary().statistics
        self.assertEqual(stats.message_count, 3 * n + 2)

    def test_first_and_last_pose(self):
        poses = [
            (m.log_time, json.loads(m.data))
            for _, channel, m in self.messages()
            if channel.topic.endswith("/pose")
        ]
        times = [t for t, _ in poses]
        self.assertEqual(times, sorted(times))
        for (_, pose), frame in ((poses[0], self.frames[0]), (poses[-1], self.frames[-1])):
            p = pose["pose"]["position"]
            self.assertEqual([p["x"], p["y"], p["z"]], frame["position"])
            q = pose["pose"]["orientation"]
            self.assertEqual([q["x"], q["y"], q["z"], q["w"]], frame["orientation"])
            self.assertEqual(pose["frame_id"], "world")
        span = (poses[-1][0] - poses[0][0]) / 1e9
        self.assertAlmostEqual(span, self.frames[-1]["t"] - self.frames[0]["t"], places=6)

    def test_scene_and_path(self):
        by_topic = {}
        for _, channel, m in self.messages():
            by_topic.setdefault(channel.topic.rsplit("/", 1)[1], []).append(json.loads(m.data))
        scene = by_topic["scene"][0]
        spheres = scene["entities"][0]["spheres"]
        self.assertEqual(len(spheres), 4, "one sphere per waypoint")
        path = by_topic["planned_path"][0]["poses"]
        end = path[-1]["position"]
        self.assertAlmostEqual(end["x"], 0.0, places=9)
        self.assertAlmostEqual(end["y"], 1.0, places=9)
        self.assertAlmostEqual(end["z"], 1.0, places=9)


if __name__ == "__main__":
    result = unittest.main(exit=False, verbosity=2).result
    sys.exit(0 if result.wasSuccessful() else 1)

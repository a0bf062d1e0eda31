"""The Crazyflie export read by the Crazyflie Python library and by NumPy.

Each plan document below is exported by `cargo run --example crazyflie_export`; then
- the binary equals, byte for byte, what cflib's TrajectoryMemory writes for Poly4D pieces
  made from the plan's own coefficients (its upload code, with the radio replaced by a
  recorder);
- the CSV, loaded as Crazyswarm's uav_trajectory loads it, holds the same coefficients
  and reproduces the plan's samples to 1e-5 m;
- the summary's pieces, bytes and fit agree with the binary, and a NumPy float32
  evaluation of the binary stays within its error figures.

Run by tests/crazyflie/run.sh, which sets up the venv.
"""

import json
import os
import struct
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np
from cflib.crazyflie.mem import MemoryElement, Poly4D, TrajectoryMemory

ROOT = Path(__file__).resolve().parents[2]
HEADER = "duration," + ",".join(
    f"{axis}^{i}" for axis in ("x", "y", "z", "yaw") for i in range(8)
)
MEMORY_BYTES = 4096


def zigzag(n):
    return [[0.5 * i, 0.7 * (i % 2), 1.0 + 0.1 * (i % 3), 0.05 * i] for i in range(n)]


PLANS = {
    "room-degree-7": {
        "waypoints": [
            [0, 0, 0.5, 0], [1.5, 0.2, 1.0, 0.8], [1.0, 1.7, 1.4, 2.2],
            [-0.6, 1.1, 0.8, 3.9], [0, 0, 0.5, 5.5],
        ],
        "planner": {"degree": 7},
    },
    "stops-degree-5": {
        "waypoints": [[0, 0, 1], [2, 0, 1], [2, 2, 1.5], [0, 2, 1]],
        "planner": {"degree": 5, "continuity": "stop"},
    },
    "long-degree-3": {"waypoints": zigzag(40), "planner": {"degree": 3}},
}


def export(doc, out):
    path = out / "plan.json"
    path.write_text(json.dumps(doc))
    return subprocess.run(
        ["cargo", "run", "--quiet", "--locked", "--example", "crazyflie_export", "--",
         str(path), str(out)],
        cwd=ROOT, capture_output=True, text=True,
    )


class Recorder:
    """Stands in for cflib's memory handler, which would send the bytes by radio."""

    def __init__(self):
        self.writes = []

    def write(self, mem, addr, data, flush_queue=False):
        self.writes.append((addr, bytes(data)))


def cflib_bytes(pieces):
    recorder = Recorder()
    memory = TrajectoryMemory(id=0, type=MemoryElement.TYPE_TRAJ, size=MEMORY_BYTES,
                              mem_handler=recorder)
    memory.trajectory = [
        Poly4D(p["duration"], Poly4D.Poly(p["x"]), Poly4D.Poly(p["y"]),
               Poly4D.Poly(p["z"]), Poly4D.Poly(p["yaw"]))
        for p in pieces
    ]
    written = memory.write_data(lambda *args: None)
    assert len(recorder.writes) == 1, recorder.writes
    addr, data = recorder.writes[0]
    assert addr == 0 and written == len(data)
    return data


def check_binary(out, coefficients):
    ours = (out / "trajectory.bin").read_bytes()
    pieces = coefficients["pieces"]
    theirs = cflib_bytes(pieces)
    assert len(ours) == 132 * len(pieces), (len(ours), len(pieces))
    assert ours == theirs, first_difference(ours, theirs)
    for j, p in enumerate(pieces):
        values = struct.unpack_from("<33f", ours, 132 * j)
        want = [*p["x"], *p["y"], *p["z"], *p["yaw"], p["duration"]]
        assert np.array_equal(np.float32(values), np.float32(want)), j


def first_difference(a, b):
    for i, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return f"first difference at byte {i} (piece {i // 132}, value {i % 132 // 4})"
    return f"lengths {len(a)} and {len(b)}"


def horner(c, t):
    x = 0.0
    for ci in reversed(c):
        x = x * t + ci
    return x


def check_csv(out, coefficients):
    text = (out / "trajectory.csv").read_text()
    assert text.splitlines()[0] == HEADER, text.splitlines()[0]
    data = np.atleast_2d(np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1,
                                    usecols=range(33)))
    pieces = coefficients["pieces"]
    assert data.shape == (len(pieces), 33), data.shape
    for row, p in zip(data, pieces):
        assert row[0] == p["duration"]
        assert list(row[1:]) == [*p["x"], *p["y"], *p["z"], *p["yaw"]]
    samples = coefficients["samples"]
    worst = 0.0
    for t, position, yaw in zip(samples["t"], samples["position"], samples["yaw"]):
        start = 0.0
        for j, row in enumerate(data):
            if t < start + row[0] or j == len(data) - 1:
                break
            start += row[0]
        tau = min(t - start, row[0])
        got = [horner(row[1 + 8 * a: 9 + 8 * a], tau) for a in range(4)]
        worst = max(worst, float(np.linalg.norm(np.subtract(got[:3], position))))
        assert abs(got[3] - yaw) < 1e-5, (t, got[3], yaw)
    assert worst < 1e-5, worst


def check_summary(out, coefficients):
    summary = json.loads((out / "summary.json").read_text())
    binary = (out / "trajectory.bin").read_bytes()
    pieces = coefficients["pieces"]
    assert summary["pieces"] == len(pieces)
    assert summary["bytes"] == len(binary)
    assert summary["fits"] == (len(binary) <= MEMORY_BYTES)
    assert summary["memory_bytes"] == MEMORY_BYTES and summary["max_pieces"] == 31
    assert 0 < summary["max_position_error_m"] <= summary["position_error_bound_m"] < 1e-3
    # the firmware's polyval in float32, from the binary, at the plan's 100 Hz samples
    starts = np.concatenate([[0.0], np.cumsum([p["duration"] for p in pieces])])
    worst = 0.0
    samples = coefficients["samples"]
    for t, position in zip(samples["t"], samples["position"]):
        j = min(int(np.searchsorted(starts, t, side="right")) - 1, len(pieces) - 1)
        tau = np.float32(min(t - starts[j], pieces[j]["duration"]))
        values = np.frombuffer(binary, dtype="<f4", count=33, offset=132 * j)
        got = []
        for a in range(3):
            x = np.float32(0.0)
            for c in values[8 * a: 8 * a + 8][::-1]:
                x = np.float32(x * tau + c)
            got.append(float(x))
        worst = max(worst, float(np.linalg.norm(np.subtract(got, position))))
    assert worst <= summary["position_error_bound_m"], (worst, summary)
    # the same evaluation as the summary's, on a subset of its samples
    assert worst <= summary["max_position_error_m"] * (1 + 1e-3) + 1e-12, (worst, summary)
    return summary


def check_plan(name, doc):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        run = export(doc, out)
        assert run.returncode == 0, run.stderr
        coefficients = json.loads((out / "coefficients.json").read_text())
        check_binary(out, coefficients)
        check_csv(out, coefficients)
        summary = check_summary(out, coefficients)
        if not summary["fits"]:
            assert "trajectory memory" in run.stderr, run.stderr
        print(f"  {name}: {summary['pieces']} pieces, {summary['bytes']} bytes, "
              f"fits {summary['fits']}, float32 error {summary['max_position_error_m']:.2e} m "
              f"(bound {summary['position_error_bound_m']:.2e} m)")


def check_degree_9_refused():
    with tempfile.TemporaryDirectory() as tmp:
        doc = {"waypoints": PLANS["room-degree-7"]["waypoints"], "planner": {"degree": 9}}
        run = export(doc, Path(tmp))
        assert run.returncode == 2, (run.returncode, run.stderr)
        assert "planner.degree" in run.stderr, run.stderr
        assert not (Path(tmp) / "trajectory.bin").exists()


def main():
    import cflib.crazyflie.mem.trajectory_memory as memory_module

    print(f"cflib trajectory memory from {memory_module.__file__}")
    cases = [(f"{name} matches cflib", lambda n=name, d=doc: check_plan(n, d))
             for name, doc in PLANS.items()]
    cases.append(("degree 9 is refused naming planner.degree", check_degree_9_refused))
    passed = failed = 0
    for label, case in cases:
        try:
            case()
            passed += 1
            print(f"ok: {label}")
        except Exception:  # noqa: BLE001 - every failure is reported, then counted
            failed += 1
            print(f"FAILED: {label}")
            traceback.print_exc()
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    os.environ.setdefault("CARGO_TERM_COLOR", "never")
    sys.exit(main())

"""Plan, fly, wait for and read one flight through the generated client, as a user's
script would; every step checks what the service answered."""

import os
import time

from quadflight_client import AuthenticatedClient, Client
from quadflight_client.api.flights import create_flight, get_flight, telemetry
from quadflight_client.api.plans import create_plan
from quadflight_client.models import (
    ErrorBody,
    FlightDocument,
    FlightResource,
    PlanDocument,
    PlanResource,
    Status,
    Telemetry,
)

URL = os.environ["QUADFLIGHT_URL"]
client = AuthenticatedClient(base_url=URL, token=os.environ["QUADFLIGHT_TOKEN"])

waypoints = [[0, 0, 1], [2, 0, 1], [2, 2, 1.5, 1.57]]

plan = create_plan.sync(client=client, body=PlanDocument.from_dict({"waypoints": waypoints}))
assert isinstance(plan, PlanResource), plan
assert plan.degree == 5 and len(plan.waypoints) == 3, plan
assert plan.feasibility.feasible, plan.feasibility

flight = create_flight.sync(
    client=client,
    body=FlightDocument.from_dict({"plan_id": plan.id, "name": "from Python"}),
)
assert isinstance(flight, FlightResource), flight
assert flight.status == Status.QUEUED, flight.status

deadline = time.monotonic() + 60
while True:
    done = get_flight.sync(flight.id, client=client)
    assert isinstance(done, FlightResource), done
    if done.status in (Status.COMPLETED, Status.FAILED):
        break
    assert time.monotonic() < deadline, f"still {done.status}"
    time.sleep(0.1)
assert done.status == Status.COMPLETED, done
report = done.report
assert report.outcome == "completed" and report.tracked, report
assert abs(report.planned_distance_m - plan.planned_distance_m) < 1e-9

frames = telemetry.sync(flight.id, client=client)
assert isinstance(frames, Telemetry), frames
assert frames.count == len(frames.frames) == report.frames, (frames.count, report.frames)
last = frames.frames[-1]
assert abs(last.position[0] - 2) < 0.05 and abs(last.position[1] - 2) < 0.05, last.position

# without the token the same call is refused with the API's error shape
anonymous = Client(base_url=URL)
refused = get_flight.sync_detailed(flight.id, client=anonymous)
assert refused.status_code == 401, refused.status_code

bad = create_plan.sync(client=client, body=PlanDocument.from_dict({"waypoints": [[0, 0, 0]]}))
assert isinstance(bad, ErrorBody) and bad.error.field == "waypoints", bad

print(f"python client: planned {plan.id}, flew {flight.id} ({len(frames.frames)} frames), all checks passed")

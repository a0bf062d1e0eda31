-- The job queue shared by replicas. A queued flight is claimed by one statement that
-- sets `replica` and `lease_until` (by the database's clock); the holder renews the
-- lease while it flies, and any replica's reaper puts a flight whose lease ran out
-- back in the queue. `cancel_requested` asks the holder, whichever replica it is, to
-- stop the flight: it reads the flag when it renews.
ALTER TABLE flights ADD COLUMN cancel_requested BOOLEAN NOT NULL DEFAULT false;

-- The reaper's scan: running flights by lease expiry.
CREATE INDEX flights_running_lease ON flights (lease_until) WHERE status = 'running';

-- Studies are flown by one replica at a time, under a lease of their own.
ALTER TABLE studies ADD COLUMN replica TEXT;
ALTER TABLE studies ADD COLUMN lease_until TIMESTAMPTZ;

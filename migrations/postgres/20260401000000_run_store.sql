-- Run store schema on PostgreSQL: plans and flights of the quadflight service.
--
-- The same tables and meanings as the SQLite schema (migrations/sqlite), so both
-- backends pass one contract suite. Timestamps are RFC 3339 text in UTC, as there:
-- the store promises values back to the nanosecond, and TIMESTAMPTZ keeps
-- microseconds. They compare as instants with a `::timestamptz` cast. JSON documents
-- are TEXT, kept as written (JSONB would rewrite numbers and key order).

CREATE TABLE plans (
    id         TEXT NOT NULL PRIMARY KEY,
    created_at TEXT NOT NULL,
    request    TEXT NOT NULL,
    plan       TEXT NOT NULL
);

-- Monotonic counters. `flight_seq` hands out `flights.seq`. A sequence would leave a
-- gap for every failed insert and could hand a later commit a lower number; the
-- counter row is updated in the inserting statement, so a failed insert consumes
-- nothing and numbers follow commit order (which keeps pagination cursors stable).
CREATE TABLE store_counters (
    name  TEXT   NOT NULL PRIMARY KEY,
    value BIGINT NOT NULL
);

INSERT INTO store_counters (name, value) VALUES ('flight_seq', 0);

CREATE TABLE flights (
    id              TEXT   NOT NULL PRIMARY KEY,
    seq             BIGINT NOT NULL UNIQUE,
    status          TEXT   NOT NULL
        CHECK (status IN ('queued', 'running', 'completed', 'failed', 'cancelled')),
    created_at      TEXT   NOT NULL,
    started_at      TEXT,
    finished_at     TEXT,
    request         TEXT   NOT NULL,
    report          TEXT,
    error           TEXT,
    attempts        BIGINT NOT NULL DEFAULT 0,
    telemetry_bytes BIGINT,
    -- Room for a queue shared by several replicas: which replica holds the flight and
    -- until when (by the database's clock, hence TIMESTAMPTZ). Not used yet.
    replica         TEXT,
    lease_until     TIMESTAMPTZ
);

-- Listing by status, newest first; the UNIQUE constraint on seq already
-- provides the index for the unfiltered listing.
CREATE INDEX flights_status_seq ON flights (status, seq);

-- Telemetry blobs (already compressed) live apart from the flight rows so listings
-- never read them. PostgreSQL would try to compress them again: store them as they are.
CREATE TABLE flight_telemetry (
    flight_id TEXT  NOT NULL PRIMARY KEY REFERENCES flights (id) ON DELETE CASCADE,
    data      BYTEA NOT NULL
);
ALTER TABLE flight_telemetry ALTER COLUMN data SET STORAGE EXTERNAL;

-- A single row rewritten by readiness probes to prove the database is writable.
CREATE TABLE store_heartbeat (
    id      BIGINT NOT NULL PRIMARY KEY,
    beat_at TEXT   NOT NULL
);

INSERT INTO store_heartbeat (id, beat_at) VALUES (1, '1970-01-01T00:00:00Z');

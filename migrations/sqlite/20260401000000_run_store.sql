-- Run store schema: plans and flights of the quadflight service.
--
-- Kept to portable SQL so the same statements can later run on PostgreSQL:
-- TEXT ids, RFC 3339 timestamps stored as TEXT, BIGINT counters, JSON
-- documents stored as TEXT. The only SQLite-specific spelling is BLOB for the
-- telemetry payload (BYTEA on PostgreSQL).

CREATE TABLE plans (
    id         TEXT NOT NULL PRIMARY KEY,
    created_at TEXT NOT NULL,
    request    TEXT NOT NULL,
    plan       TEXT NOT NULL
);

-- Monotonic counters. `flight_seq` hands out `flights.seq`; values are never
-- reused, even after the newest flight is deleted, so pagination cursors
-- stay meaningful.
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
    telemetry_bytes BIGINT
);

-- Listing by status, newest first; the UNIQUE constraint on seq already
-- provides the index for the unfiltered listing.
CREATE INDEX flights_status_seq ON flights (status, seq);

-- Telemetry blobs live apart from the flight rows so listings never read them.
CREATE TABLE flight_telemetry (
    flight_id TEXT NOT NULL PRIMARY KEY REFERENCES flights (id) ON DELETE CASCADE,
    data      BLOB NOT NULL
);

-- A single row rewritten by readiness probes to prove the database is writable.
CREATE TABLE store_heartbeat (
    id      BIGINT NOT NULL PRIMARY KEY,
    beat_at TEXT   NOT NULL
);

INSERT INTO store_heartbeat (id, beat_at) VALUES (1, '1970-01-01T00:00:00Z');

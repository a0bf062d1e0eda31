-- Worlds, flight names and tags, and idempotency keys (as in migrations/sqlite).

-- Stored worlds (obstacle maps). The document and its summary are JSON text, kept
-- as written. `seq` orders listings newest first, as for flights.
CREATE TABLE worlds (
    id         TEXT   NOT NULL PRIMARY KEY,
    seq        BIGINT NOT NULL UNIQUE,
    created_at TEXT   NOT NULL,
    name       TEXT,
    document   TEXT   NOT NULL,
    summary    TEXT   NOT NULL
);

INSERT INTO store_counters (name, value) VALUES ('world_seq', 0);

-- `world_id` is the world a flight flew in, kept for the record after the flight
-- finishes and after the world is deleted. `active_world_id` holds the same id only
-- while the flight is queued or running (the statements that finish a flight clear
-- it); its foreign key is what refuses to delete a world in use, and what refuses a
-- flight whose world is gone, both inside the database, so no insert can slip past
-- a delete.
ALTER TABLE flights ADD COLUMN world_id TEXT;
ALTER TABLE flights ADD COLUMN active_world_id TEXT REFERENCES worlds (id);
ALTER TABLE flights ADD COLUMN name TEXT;
-- The tags as given: a JSON array of strings.
ALTER TABLE flights ADD COLUMN tags TEXT NOT NULL DEFAULT '[]';

CREATE INDEX flights_active_world ON flights (active_world_id);
CREATE INDEX flights_name_seq ON flights (name, seq);

-- Each distinct tag of a flight, for listing by tag newest first.
CREATE TABLE flight_tags (
    tag TEXT   NOT NULL,
    seq BIGINT NOT NULL REFERENCES flights (seq) ON DELETE CASCADE,
    PRIMARY KEY (tag, seq)
);
CREATE INDEX flight_tags_seq ON flight_tags (seq);

-- Idempotency keys. `created_at` is RFC 3339 in UTC with all nine fractional digits,
-- so that text order is time order for the purge; byte order ("C"), whatever the
-- database's collation.
CREATE TABLE idempotency_keys (
    scope       TEXT NOT NULL,
    key         TEXT NOT NULL,
    body_sha256 TEXT NOT NULL,
    target_id   TEXT NOT NULL,
    created_at  TEXT COLLATE "C" NOT NULL,
    PRIMARY KEY (scope, key)
);
CREATE INDEX idempotency_keys_created ON idempotency_keys (created_at);

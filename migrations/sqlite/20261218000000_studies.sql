-- Studies: campaigns of flights. A study's document is JSON text kept as written;
-- `seq` orders listings newest first, as for flights and worlds. The counters are
-- moved in the statement that stores a batch of runs, so they always equal the runs
-- stored.
CREATE TABLE studies (
    id          TEXT   NOT NULL PRIMARY KEY,
    seq         BIGINT NOT NULL UNIQUE,
    created_at  TEXT   NOT NULL,
    name        TEXT,
    status      TEXT   NOT NULL
        CHECK (status IN ('queued', 'running', 'completed', 'cancelled', 'failed')),
    runs_total  BIGINT NOT NULL,
    runs_done   BIGINT NOT NULL DEFAULT 0,
    runs_failed BIGINT NOT NULL DEFAULT 0,
    started_at  TEXT,
    finished_at TEXT,
    error       TEXT,
    document    TEXT   NOT NULL,
    -- What the service last wrote of the study's results (its aggregate and front):
    -- JSON text, opaque to the store.
    results     TEXT
);

INSERT INTO store_counters (name, value) VALUES ('study_seq', 0);

CREATE INDEX studies_status ON studies (status);

-- One row per run. The primary key is what stores a run at most once: a study that
-- resumes after a crash may fly a run again, and only its first row counts.
CREATE TABLE study_runs (
    study_id  TEXT    NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    idx       BIGINT  NOT NULL,
    failed    BOOLEAN NOT NULL,
    row_json  TEXT    NOT NULL,
    flight_id TEXT,
    PRIMARY KEY (study_id, idx)
);

-- Where a flight's data came from: `simulated` (flown by the engine) or `recorded`
-- (a real vehicle's log, imported against a plan).
ALTER TABLE flights ADD COLUMN source TEXT NOT NULL DEFAULT 'simulated';

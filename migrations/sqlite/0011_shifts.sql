-- Shifts (docs/fleet.md §9, docs/api.md "Shifts"): a fleet request that stays open while the day
-- runs. A shift's row keeps what it plans (`doc_json`: its fleet request with every group known
-- so far, in shift seconds, its `replan` and `dispatch`) and where it is (`state_json`: its
-- triggers, time line, groups and revisions), both written whole by the one replica that holds
-- the row's lock. Each revision is a fleet plan of its own, on the one queue, owned by its
-- shift (`fleet_plans.shift_id`): it sends no event, answers 409 to its own cancel and DELETE,
-- and goes with its shift.
CREATE TABLE shifts (
    id               TEXT PRIMARY KEY,
    status           TEXT NOT NULL CHECK (status IN ('active', 'ended')),
    label            TEXT,
    starts_at        TEXT NOT NULL,      -- the wall-clock time of shift second 0
    horizon_s        REAL NOT NULL,
    doc_json         TEXT NOT NULL,
    state_json       TEXT NOT NULL,
    idempotency_key  TEXT UNIQUE,
    body_sha256      TEXT NOT NULL,
    notify_url       TEXT,
    created_at       TEXT NOT NULL,
    updated_at       TEXT NOT NULL,
    ended_at         TEXT
);
CREATE INDEX shifts_status ON shifts (status);

ALTER TABLE fleet_plans ADD COLUMN shift_id TEXT REFERENCES shifts (id) ON DELETE CASCADE;
CREATE INDEX fleet_plans_shift ON fleet_plans (shift_id);

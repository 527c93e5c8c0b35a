-- Shifts (docs/fleet.md §9), as migrations/sqlite 0011 with PostgreSQL's types: the shift's
-- document and state as JSON text, written whole under the row's lock; each revision a fleet
-- plan owned by its shift.
CREATE TABLE shifts (
    id               TEXT PRIMARY KEY,
    status           TEXT NOT NULL CHECK (status IN ('active', 'ended')),
    label            TEXT,
    starts_at        TIMESTAMPTZ NOT NULL,
    horizon_s        DOUBLE PRECISION NOT NULL,
    doc_json         TEXT NOT NULL,
    state_json       TEXT NOT NULL,
    idempotency_key  TEXT UNIQUE,
    body_sha256      TEXT NOT NULL,
    notify_url       TEXT,
    created_at       TIMESTAMPTZ NOT NULL,
    updated_at       TIMESTAMPTZ NOT NULL,
    ended_at         TIMESTAMPTZ
);
CREATE INDEX shifts_status ON shifts (status);

ALTER TABLE fleet_plans ADD COLUMN shift_id TEXT REFERENCES shifts (id) ON DELETE CASCADE;
CREATE INDEX fleet_plans_shift ON fleet_plans (shift_id);

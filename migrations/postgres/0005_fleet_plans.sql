-- Fleet plans (docs/fleet.md), the second kind of job ('fleet_plan'), as migrations/sqlite 0008 with
-- PostgreSQL's types. The request and the result are kept whole as JSON text.
CREATE TABLE fleet_plans (
    id               TEXT PRIMARY KEY,             -- UUID v7, from the same generator as plans' ids
    status           TEXT NOT NULL
                     CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    label            TEXT,
    request_json     TEXT NOT NULL,
    idempotency_key  TEXT UNIQUE,
    body_sha256      TEXT NOT NULL,
    created_at       TIMESTAMPTZ NOT NULL,
    started_at       TIMESTAMPTZ,
    finished_at      TIMESTAMPTZ,
    result_json      TEXT,
    error_code       TEXT,
    error_detail     TEXT,
    notify_url       TEXT
);
CREATE INDEX fleet_plans_status_id ON fleet_plans (status, id);
CREATE INDEX fleet_plans_finished_at ON fleet_plans (finished_at) WHERE finished_at IS NOT NULL;
CREATE INDEX fleet_plans_keyed_created_at ON fleet_plans (created_at) WHERE idempotency_key IS NOT NULL;

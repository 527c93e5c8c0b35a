-- Fleet plans (docs/fleet.md), the second kind of job ('fleet_plan'): one row per accepted fleet
-- request, with the same life as a plan's row. The request and the result are kept whole as JSON:
-- a fleet result is one document (robots' segments, chargers' sessions, comparisons), read back
-- whole and never queried by its parts.
CREATE TABLE fleet_plans (
    id               TEXT PRIMARY KEY,             -- UUID v7, from the same generator as plans' ids
    status           TEXT NOT NULL
                     CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    label            TEXT,
    request_json     TEXT NOT NULL,                -- the normalised request, every default filled in
    idempotency_key  TEXT UNIQUE,                  -- the Idempotency-Key header, when given
    body_sha256      TEXT NOT NULL,                -- hex SHA-256 of the request body as received
    created_at       TEXT NOT NULL,
    started_at       TEXT,                         -- when the latest attempt was claimed
    finished_at      TEXT,
    result_json      TEXT,                         -- the fleet result, once succeeded
    error_code       TEXT,                         -- solver_error (a valid fleet request has a plan)
    error_detail     TEXT,
    notify_url       TEXT                          -- the webhook target, when the request has one
);
CREATE INDEX fleet_plans_status_id ON fleet_plans (status, id);
CREATE INDEX fleet_plans_finished_at ON fleet_plans (finished_at);

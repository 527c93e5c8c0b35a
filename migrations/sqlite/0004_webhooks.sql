-- Webhooks (docs/api.md "Webhooks"): the target of each plan, and the durable outbox of
-- final events. An event is written in the same transaction as its plan's final status,
-- and goes with its plan when the plan is deleted or swept.
ALTER TABLE plans ADD COLUMN notify_url TEXT;

CREATE TABLE deliveries (
    plan_id          TEXT PRIMARY KEY REFERENCES plans (id) ON DELETE CASCADE,
    event_id         TEXT NOT NULL UNIQUE,             -- webhook-id, the same on every attempt
    url              TEXT NOT NULL,
    body             TEXT NOT NULL,                    -- the event, as sent
    status           TEXT NOT NULL CHECK (status IN ('pending', 'delivered', 'failed')),
    attempts         INTEGER NOT NULL DEFAULT 0,
    created_ms       INTEGER NOT NULL,                 -- Unix ms: retries end 24 h after it
    next_attempt_ms  INTEGER NOT NULL,                 -- Unix ms of the next attempt (or the
                                                       -- end of a claimed attempt's lease)
    last_error       TEXT,
    delivered_at     TEXT
);
CREATE INDEX deliveries_due ON deliveries (status, next_attempt_ms);

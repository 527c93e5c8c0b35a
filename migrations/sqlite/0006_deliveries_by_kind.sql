-- The webhook outbox serves every kind of job (issue 21): an event is keyed by its subject's kind and
-- id, as jobs are, without the foreign key to `plans` (subjects of different kinds live in different
-- tables). A subject's event is deleted with its job when the subject is deleted or swept
-- (store/queue.rs `remove`). Existing events keep every column, under kind 'plan'.
CREATE TABLE deliveries_by_kind (
    kind             TEXT NOT NULL,                    -- the subject's kind: 'plan'
    subject_id       TEXT NOT NULL,                    -- the kind's subject (a plan's id)
    event_id         TEXT NOT NULL UNIQUE,             -- webhook-id, the same on every attempt
    url              TEXT NOT NULL,
    body             TEXT NOT NULL,                    -- the event, as sent
    status           TEXT NOT NULL CHECK (status IN ('pending', 'delivered', 'failed')),
    attempts         INTEGER NOT NULL DEFAULT 0,
    created_ms       INTEGER NOT NULL,                 -- Unix ms: retries end 24 h after it
    next_attempt_ms  INTEGER NOT NULL,                 -- Unix ms of the next attempt (or the
                                                       -- end of a claimed attempt's lease)
    last_error       TEXT,
    delivered_at     TEXT,
    PRIMARY KEY (kind, subject_id)
);
INSERT INTO deliveries_by_kind (kind, subject_id, event_id, url, body, status, attempts, created_ms,
                                next_attempt_ms, last_error, delivered_at)
    SELECT 'plan', plan_id, event_id, url, body, status, attempts, created_ms, next_attempt_ms,
           last_error, delivered_at
    FROM deliveries;
DROP TABLE deliveries;
ALTER TABLE deliveries_by_kind RENAME TO deliveries;
CREATE INDEX deliveries_due ON deliveries (status, next_attempt_ms);

-- Jobs have a kind (issue 21): a job has its own id, a `kind` ('plan' for every job so far) and the id
-- of its subject (the plan, for a plan job). The queue's rules work on jobs alone; each kind keeps its
-- subject in its own tables. A subject's job goes with it when the kind deletes it (there is no
-- foreign key: subjects of different kinds live in different tables). Existing jobs keep their plan's
-- id as their own (both UUID v7, so the queue's oldest-first order is kept), and every column.
CREATE TABLE jobs_with_kinds (
    id               TEXT PRIMARY KEY,             -- UUID v7: the queue serves the oldest first
    kind             TEXT NOT NULL,                -- the job's kind: 'plan'
    subject_id       TEXT NOT NULL,                -- the kind's subject (a plan's id)
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done')),
    attempts         INTEGER NOT NULL DEFAULT 0,
    lease_owner      TEXT,
    heartbeat_at     TEXT,
    lease_expires_ms INTEGER,
    last_error       TEXT,
    UNIQUE (kind, subject_id)
);
INSERT INTO jobs_with_kinds (id, kind, subject_id, state, attempts, lease_owner, heartbeat_at,
                             lease_expires_ms, last_error)
    SELECT plan_id, 'plan', plan_id, state, attempts, lease_owner, heartbeat_at, lease_expires_ms,
           last_error
    FROM jobs;
DROP TABLE jobs;
ALTER TABLE jobs_with_kinds RENAME TO jobs;
CREATE INDEX jobs_state_id ON jobs (state, id);

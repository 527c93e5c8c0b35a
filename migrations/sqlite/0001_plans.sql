-- Plans, their job queue and their results (docs/service.md).
-- Times are RFC 3339 UTC text with microseconds ("2026-01-02T03:04:05.678901Z"), so that they sort
-- as text; the lease deadline is an integer of Unix milliseconds, so that it compares as a number.

-- One row per accepted plan request.
CREATE TABLE plans (
    id               TEXT PRIMARY KEY,             -- UUID v7: sorts by creation time
    status           TEXT NOT NULL
                     CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    label            TEXT,
    request_json     TEXT NOT NULL,                -- the normalised request, every default filled in
    idempotency_key  TEXT UNIQUE,                  -- the Idempotency-Key header, when given
    body_sha256      TEXT NOT NULL,                -- hex SHA-256 of the request body as received
    created_at       TEXT NOT NULL,
    started_at       TEXT,                         -- when the latest attempt was claimed
    finished_at      TEXT,
    error_code       TEXT,                         -- infeasible | no_solution_in_time_limit | solver_error
    error_detail     TEXT
);
CREATE INDEX plans_status_id ON plans (status, id);

-- The solve job of each plan (one-to-one). A worker leases it: lease_owner is the worker,
-- heartbeat_at the last sign of life, lease_expires_ms the deadline after which the job goes back to
-- the queue. The row stays after the job is done, as the record of its attempts.
CREATE TABLE jobs (
    plan_id          TEXT PRIMARY KEY REFERENCES plans (id) ON DELETE CASCADE,
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done')),
    attempts         INTEGER NOT NULL DEFAULT 0,
    lease_owner      TEXT,
    heartbeat_at     TEXT,
    lease_expires_ms INTEGER,
    last_error       TEXT
);
-- The queue is served oldest first: plan ids are UUID v7, so they sort by creation time.
CREATE INDEX jobs_state_plan ON jobs (state, plan_id);

-- Solver statistics and the plan-wide numbers of a succeeded plan.
CREATE TABLE plan_results (
    plan_id                    TEXT PRIMARY KEY REFERENCES plans (id) ON DELETE CASCADE,
    solver_status              TEXT NOT NULL,      -- optimal | time_limit
    objective_ah               REAL NOT NULL,
    best_bound_ah              REAL NOT NULL,
    mip_gap                    REAL NOT NULL,
    build_ms                   REAL NOT NULL,
    solve_ms                   REAL NOT NULL,
    variables                  INTEGER NOT NULL,
    binaries                   INTEGER NOT NULL,
    constraints                INTEGER NOT NULL,
    target_soc                 REAL,               -- decisions: null in per-group mode
    speed_mps                  REAL,
    c_rate                     REAL,
    drive_time_rel_error       REAL NOT NULL,
    charge_time_rel_error      REAL NOT NULL,
    product_rel_error          REAL NOT NULL,
    objective_rel_error        REAL NOT NULL,
    baseline_target_soc        REAL NOT NULL,
    baseline_speed_mps         REAL NOT NULL,
    baseline_c_rate            REAL NOT NULL,
    baseline_adjusted          INTEGER NOT NULL,
    savings_objective_pct      REAL NOT NULL,
    savings_fade_pct           REAL NOT NULL,
    savings_life_days          REAL NOT NULL,
    calendar_ah_per_h          REAL NOT NULL,
    calendar_ah_per_soc_h      REAL NOT NULL,
    charge_ah_per_soc_json     TEXT NOT NULL,      -- JSON array, one coefficient per group
    c_rate_stress_per_c        REAL NOT NULL,
    delay_ah_per_h             REAL NOT NULL
);

-- One row per schedule entry, of the plan and of the baseline.
CREATE TABLE schedule_entries (
    plan_id          TEXT NOT NULL REFERENCES plans (id) ON DELETE CASCADE,
    series           TEXT NOT NULL CHECK (series IN ('plan', 'baseline')),
    position         INTEGER NOT NULL,             -- 0-based index of the group
    group_id         TEXT NOT NULL,
    release_s        REAL NOT NULL,
    start_s          REAL NOT NULL,
    delay_s          REAL NOT NULL,
    drive_s          REAL NOT NULL,
    charge_s         REAL NOT NULL,
    idle_s           REAL NOT NULL,
    speed_mps        REAL NOT NULL,
    c_rate           REAL,
    soc_start        REAL NOT NULL,
    soc_after_tasks  REAL NOT NULL,
    soc_after_charge REAL NOT NULL,
    PRIMARY KEY (plan_id, series, position)
);

-- One row per degradation estimate (and the exact objective on the same schedule),
-- of the plan and of the baseline.
CREATE TABLE estimates (
    plan_id               TEXT NOT NULL REFERENCES plans (id) ON DELETE CASCADE,
    series                TEXT NOT NULL CHECK (series IN ('plan', 'baseline')),
    cycle_fade_ah         REAL NOT NULL,
    calendar_fade_ah      REAL NOT NULL,
    total_fade_ah         REAL NOT NULL,
    total_fade_pct        REAL NOT NULL,
    total_delay_s         REAL NOT NULL,
    projected_life_days   REAL NOT NULL,
    objective_charge_ah   REAL NOT NULL,
    objective_calendar_ah REAL NOT NULL,
    objective_delay_ah    REAL NOT NULL,
    objective_total_ah    REAL NOT NULL,
    PRIMARY KEY (plan_id, series)
);

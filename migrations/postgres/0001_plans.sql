-- Plans, their job queue and their results, on PostgreSQL (docs/service.md, docs/deploy.md).
-- The same tables and columns as the SQLite schema (migrations/sqlite, 0001 to 0004 folded into one),
-- with PostgreSQL's types: times are TIMESTAMPTZ (microseconds, as the SQLite text keeps), the lease
-- and delivery deadlines BIGINT Unix milliseconds, numbers DOUBLE PRECISION and BIGINT.

-- One row per accepted plan request.
CREATE TABLE plans (
    id               TEXT PRIMARY KEY,             -- UUID v7: sorts by creation time
    status           TEXT NOT NULL
                     CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    label            TEXT,
    request_json     TEXT NOT NULL,                -- the normalised request, every default filled in
    idempotency_key  TEXT UNIQUE,                  -- the Idempotency-Key header: INSERT … ON CONFLICT
    body_sha256      TEXT NOT NULL,                -- hex SHA-256 of the request body as received
    created_at       TIMESTAMPTZ NOT NULL,
    started_at       TIMESTAMPTZ,                  -- when the latest attempt was claimed
    finished_at      TIMESTAMPTZ,
    error_code       TEXT,                         -- infeasible | no_solution_in_time_limit | solver_error
    error_detail     TEXT,
    notify_url       TEXT                          -- the webhook target, when the request has one
);
CREATE INDEX plans_status_id ON plans (status, id);
-- The retention sweep deletes finished plans oldest first, and forgets old keys.
CREATE INDEX plans_finished_at ON plans (finished_at) WHERE finished_at IS NOT NULL;
CREATE INDEX plans_keyed_created_at ON plans (created_at) WHERE idempotency_key IS NOT NULL;

-- The solve job of each plan (one-to-one), leased by one worker of one replica at a time.
CREATE TABLE jobs (
    plan_id          TEXT PRIMARY KEY REFERENCES plans (id) ON DELETE CASCADE,
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done')),
    attempts         BIGINT NOT NULL DEFAULT 0,
    lease_owner      TEXT,
    heartbeat_at     TIMESTAMPTZ,
    lease_expires_ms BIGINT,
    last_error       TEXT
);
-- Claims take the oldest queued job (FOR UPDATE SKIP LOCKED); the queue depth counts them.
CREATE INDEX jobs_queued ON jobs (plan_id) WHERE state = 'queued';
-- Any replica requeues expired leases.
CREATE INDEX jobs_running_lease ON jobs (lease_expires_ms) WHERE state = 'running';

-- Solver statistics and the plan-wide numbers of a succeeded plan.
CREATE TABLE plan_results (
    plan_id                    TEXT PRIMARY KEY REFERENCES plans (id) ON DELETE CASCADE,
    solver_status              TEXT NOT NULL,      -- optimal | time_limit
    objective_ah               DOUBLE PRECISION NOT NULL,
    best_bound_ah              DOUBLE PRECISION NOT NULL,
    mip_gap                    DOUBLE PRECISION NOT NULL,
    build_ms                   DOUBLE PRECISION NOT NULL,
    solve_ms                   DOUBLE PRECISION NOT NULL,
    variables                  BIGINT NOT NULL,
    binaries                   BIGINT NOT NULL,
    constraints                BIGINT NOT NULL,
    target_soc                 DOUBLE PRECISION,   -- decisions: null in per-group mode
    speed_mps                  DOUBLE PRECISION,
    c_rate                     DOUBLE PRECISION,
    drive_time_rel_error       DOUBLE PRECISION NOT NULL,
    charge_time_rel_error      DOUBLE PRECISION NOT NULL,
    product_rel_error          DOUBLE PRECISION NOT NULL,
    objective_rel_error        DOUBLE PRECISION NOT NULL,
    charge_rel_error           DOUBLE PRECISION NOT NULL,
    baseline_target_soc        DOUBLE PRECISION NOT NULL,
    baseline_speed_mps         DOUBLE PRECISION NOT NULL,
    baseline_c_rate            DOUBLE PRECISION NOT NULL,
    baseline_adjusted          BOOLEAN NOT NULL,
    savings_objective_pct      DOUBLE PRECISION NOT NULL,
    savings_fade_pct           DOUBLE PRECISION NOT NULL,
    savings_life_days          DOUBLE PRECISION NOT NULL,
    calendar_ah_per_h          DOUBLE PRECISION NOT NULL,
    calendar_ah_per_soc_h      DOUBLE PRECISION NOT NULL,
    charge_ah_per_soc_json     TEXT NOT NULL,      -- JSON array, one coefficient per group
    c_rate_stress_per_c        DOUBLE PRECISION NOT NULL,
    delay_ah_per_h             DOUBLE PRECISION NOT NULL,
    total_ms                   DOUBLE PRECISION NOT NULL,
    polish_ms                  DOUBLE PRECISION NOT NULL,
    polish_rounds              BIGINT NOT NULL,
    stopped_by                 TEXT NOT NULL
                               CHECK (stopped_by IN ('optimal', 'time_limit', 'gap', 'deadline_in_polish'))
);

-- One row per schedule entry, of the plan and of the baseline.
CREATE TABLE schedule_entries (
    plan_id          TEXT NOT NULL REFERENCES plans (id) ON DELETE CASCADE,
    series           TEXT NOT NULL CHECK (series IN ('plan', 'baseline')),
    position         BIGINT NOT NULL,              -- 0-based index of the group
    group_id         TEXT NOT NULL,
    release_s        DOUBLE PRECISION NOT NULL,
    start_s          DOUBLE PRECISION NOT NULL,
    delay_s          DOUBLE PRECISION NOT NULL,
    drive_s          DOUBLE PRECISION NOT NULL,
    charge_s         DOUBLE PRECISION NOT NULL,
    idle_s           DOUBLE PRECISION NOT NULL,
    speed_mps        DOUBLE PRECISION NOT NULL,
    c_rate           DOUBLE PRECISION,
    soc_start        DOUBLE PRECISION NOT NULL,
    soc_after_tasks  DOUBLE PRECISION NOT NULL,
    soc_after_charge DOUBLE PRECISION NOT NULL,
    PRIMARY KEY (plan_id, series, position)
);

-- One row per degradation estimate (and the exact objective on the same schedule),
-- of the plan and of the baseline.
CREATE TABLE estimates (
    plan_id               TEXT NOT NULL REFERENCES plans (id) ON DELETE CASCADE,
    series                TEXT NOT NULL CHECK (series IN ('plan', 'baseline')),
    cycle_fade_ah         DOUBLE PRECISION NOT NULL,
    calendar_fade_ah      DOUBLE PRECISION NOT NULL,
    total_fade_ah         DOUBLE PRECISION NOT NULL,
    total_fade_pct        DOUBLE PRECISION NOT NULL,
    total_delay_s         DOUBLE PRECISION NOT NULL,
    projected_life_days   DOUBLE PRECISION NOT NULL,
    objective_charge_ah   DOUBLE PRECISION NOT NULL,
    objective_calendar_ah DOUBLE PRECISION NOT NULL,
    objective_delay_ah    DOUBLE PRECISION NOT NULL,
    objective_total_ah    DOUBLE PRECISION NOT NULL,
    PRIMARY KEY (plan_id, series)
);

-- The durable outbox of final webhook events (docs/api.md "Webhooks"), written in the same
-- transaction as its plan's final status.
CREATE TABLE deliveries (
    plan_id          TEXT PRIMARY KEY REFERENCES plans (id) ON DELETE CASCADE,
    event_id         TEXT NOT NULL UNIQUE,             -- webhook-id, the same on every attempt
    url              TEXT NOT NULL,
    body             TEXT NOT NULL,                    -- the event, as sent
    status           TEXT NOT NULL CHECK (status IN ('pending', 'delivered', 'failed')),
    attempts         BIGINT NOT NULL DEFAULT 0,
    created_ms       BIGINT NOT NULL,                  -- Unix ms: retries end 24 h after it
    next_attempt_ms  BIGINT NOT NULL,                  -- Unix ms of the next attempt (or the
                                                       -- end of a claimed attempt's lease)
    last_error       TEXT,
    delivered_at     TIMESTAMPTZ
);
CREATE INDEX deliveries_due ON deliveries (next_attempt_ms) WHERE status = 'pending';

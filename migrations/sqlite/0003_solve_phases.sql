-- The phases of a solve under its one deadline (docs/model.md §10, "Time limit"): the
-- whole solve's wall time, the time spent polishing and its rounds, and what stopped
-- it. Plans solved before had no deadline beyond HiGHS's: their `stopped_by` is their
-- HiGHS status, their total is build plus solve, and their polishing is unknown (0).
ALTER TABLE plan_results ADD COLUMN total_ms REAL NOT NULL DEFAULT 0;
ALTER TABLE plan_results ADD COLUMN polish_ms REAL NOT NULL DEFAULT 0;
ALTER TABLE plan_results ADD COLUMN polish_rounds INTEGER NOT NULL DEFAULT 0;
ALTER TABLE plan_results ADD COLUMN stopped_by TEXT NOT NULL DEFAULT 'optimal'
    CHECK (stopped_by IN ('optimal', 'time_limit', 'gap', 'deadline_in_polish'));
UPDATE plan_results SET stopped_by = solver_status, total_ms = build_ms + solve_ms;

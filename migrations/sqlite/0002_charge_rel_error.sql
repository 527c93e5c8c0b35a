-- The MILP's charge-term error against the true cycling fade (docs/model.md, "The charge
-- term"). Plans solved before the revised charge term have none: 0.
ALTER TABLE plan_results ADD COLUMN charge_rel_error REAL NOT NULL DEFAULT 0;

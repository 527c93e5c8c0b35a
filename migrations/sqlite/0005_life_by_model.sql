-- The life of plan and baseline under every built-in degradation model (docs/model.md
-- §3.4), a JSON array like the charge coefficients. Plans solved before it have none.
ALTER TABLE plan_results ADD COLUMN life_by_model_json TEXT NOT NULL DEFAULT '[]';

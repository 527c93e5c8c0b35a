-- The life of plan and baseline under each built-in degradation model (docs/model.md
-- §3.4, `life_by_model`), as a JSON array. Null for plans solved before the models
-- existed: they read back as an empty list.
ALTER TABLE plan_results ADD COLUMN life_by_model_json TEXT;

-- When each charge starts (docs/model.md §2.1, `objective.charge_timing`), in s from the
-- plan's start; null when the group charges nothing. Plans solved before charge timing
-- existed charged right after their tasks.
ALTER TABLE schedule_entries ADD COLUMN charge_start_s REAL;
UPDATE schedule_entries SET charge_start_s = start_s + drive_s WHERE c_rate IS NOT NULL;

-- The webhook outbox serves every kind of job (issue 21): an event is keyed by its subject's kind and
-- id, as jobs are, without the foreign key to `plans` (subjects of different kinds live in different
-- tables). A subject's event is deleted with its job when the subject is deleted or swept
-- (store/queue.rs `remove`). Existing events keep every column, under kind 'plan'.
ALTER TABLE deliveries DROP CONSTRAINT deliveries_plan_id_fkey;
ALTER TABLE deliveries DROP CONSTRAINT deliveries_pkey;
ALTER TABLE deliveries RENAME COLUMN plan_id TO subject_id;
ALTER TABLE deliveries ADD COLUMN kind TEXT NOT NULL DEFAULT 'plan';
ALTER TABLE deliveries ALTER COLUMN kind DROP DEFAULT;
ALTER TABLE deliveries ADD PRIMARY KEY (kind, subject_id);

-- Issue 18: POST /v1/selections takes an Idempotency-Key too (the same
-- change as SQLite's 0005_selection_keys.sql), so that a robot's retry of
-- a selection whose answer was lost is answered with that selection
-- instead of making a second one.
--
-- Selection and outcome keys share one namespace, and so one table: a key
-- names one request, and the primary key makes that hold whichever
-- replicas the copies reach. A key used for an outcome and then sent to
-- /v1/selections (or the other way round) is refused with a 422 that says
-- what it was used for.
--
-- A selection's key stores a reference to the selection, not a copy of its
-- response: the selection row holds the response the retry is answered
-- with. An outcome's key keeps its response as before (that copy is issue
-- 22's). Exactly one of outcome_id and selection_id is set, and a response
-- is stored exactly for an outcome's key.
ALTER TABLE idempotency_keys
    ALTER COLUMN outcome_id DROP NOT NULL,
    ALTER COLUMN response DROP NOT NULL,
    ADD COLUMN selection_id BIGINT REFERENCES selections (id),
    ADD CONSTRAINT idempotency_keys_one_use
        CHECK ((outcome_id IS NULL) <> (selection_id IS NULL)),
    ADD CONSTRAINT idempotency_keys_response_of_outcomes
        CHECK ((response IS NULL) = (outcome_id IS NULL));

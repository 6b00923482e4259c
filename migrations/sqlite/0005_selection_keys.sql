-- Issue 18: POST /v1/selections takes an Idempotency-Key too, so that a
-- robot's retry of a selection whose answer was lost is answered with that
-- selection instead of making a second one.
--
-- Selection and outcome keys share one namespace, and so one table: a key
-- names one request, and the primary key makes that hold however requests
-- race (in one batch, or on two replicas of a PostgreSQL fleet). A key used
-- for an outcome and then sent to /v1/selections (or the other way round)
-- is refused with a 422 that says what it was used for.
--
-- A selection's key stores a reference to the selection, not a copy of its
-- response: the selection row holds the response the retry is answered
-- with. An outcome's key keeps its response as before (that copy is issue
-- 22's). Exactly one of outcome_id and selection_id is set, and a response
-- is stored exactly for an outcome's key.
--
-- SQLite cannot drop a NOT NULL in place, so the table is rebuilt and its
-- rows copied (nothing references it, and the migration runs in one
-- transaction).
CREATE TABLE idempotency_keys_v2 (
    key          TEXT    PRIMARY KEY CHECK (length(key) BETWEEN 1 AND 255),
    request_hash TEXT    NOT NULL,
    outcome_id   INTEGER REFERENCES outcomes (id),
    selection_id INTEGER REFERENCES selections (id),
    response     TEXT    CHECK (response IS NULL OR json_valid(response)),
    created_at   TEXT    NOT NULL,
    CHECK ((outcome_id IS NULL) <> (selection_id IS NULL)),
    CHECK ((response IS NULL) = (outcome_id IS NULL))
) STRICT;

INSERT INTO idempotency_keys_v2 (key, request_hash, outcome_id, selection_id, response, created_at)
    SELECT key, request_hash, outcome_id, NULL, response, created_at FROM idempotency_keys;

DROP TABLE idempotency_keys;

ALTER TABLE idempotency_keys_v2 RENAME TO idempotency_keys;

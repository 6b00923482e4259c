-- suitgraph's initial schema.
--
-- Classes are stored by IRI, never by taxonomy index, so that experience
-- survives an ontology replacement (paper: similarity stays outside the Beta).
-- Domain rules are mirrored as CHECK constraints so that no code path can
-- store what the domain layer would reject. Selections and outcomes are an
-- append-only audit log, enforced by triggers.

-- Every uploaded ontology version; exactly one is active once any exists.
CREATE TABLE ontologies (
    id                   INTEGER PRIMARY KEY,
    sha256               TEXT    NOT NULL CHECK (length(sha256) = 64),
    format               TEXT    NOT NULL CHECK (format IN ('rdfxml', 'turtle')),
    source               BLOB    NOT NULL,
    classes              INTEGER NOT NULL CHECK (classes > 0),
    subclass_edges       INTEGER NOT NULL CHECK (subclass_edges >= 0),
    max_depth            INTEGER NOT NULL CHECK (max_depth >= 1),
    multi_parent_classes INTEGER NOT NULL CHECK (multi_parent_classes >= 0),
    warnings             TEXT    NOT NULL DEFAULT '[]' CHECK (json_valid(warnings)),
    active               INTEGER NOT NULL DEFAULT 0 CHECK (active IN (0, 1)),
    created_at           TEXT    NOT NULL
) STRICT;
CREATE UNIQUE INDEX ontologies_one_active ON ontologies (active) WHERE active = 1;

-- Per-action hyperparameters; an action without a row uses the defaults.
CREATE TABLE actions (
    action     TEXT    PRIMARY KEY CHECK (length(action) BETWEEN 1 AND 200),
    alpha0     REAL    NOT NULL CHECK (alpha0 > 0),
    beta0      REAL    NOT NULL CHECK (beta0 > 0),
    tau        REAL    NOT NULL CHECK (tau BETWEEN 0 AND 1),
    samples    INTEGER NOT NULL CHECK (samples BETWEEN 1 AND 100000),
    posterior  TEXT    NOT NULL CHECK (posterior IN ('paper', 'conjugate')),
    updated_at TEXT    NOT NULL,
    -- The paper's Beta(alpha0 + N+ - 1, beta0 + N- - 1) is only proper then.
    CHECK (posterior = 'conjugate' OR (alpha0 > 1 AND beta0 > 1))
) STRICT;

-- Execution models. Retired models stay: outcomes and selections refer to them.
CREATE TABLE models (
    id                  INTEGER PRIMARY KEY,
    action              TEXT    NOT NULL CHECK (length(action) BETWEEN 1 AND 200),
    mode                TEXT    NOT NULL CHECK (length(mode) BETWEEN 1 AND 200),
    object_class        TEXT    NOT NULL,
    name                TEXT    NOT NULL,
    parameters          TEXT    NOT NULL DEFAULT 'null' CHECK (json_valid(parameters)),
    uri                 TEXT,
    training_executions INTEGER NOT NULL DEFAULT 0 CHECK (training_executions >= 0),
    training_successes  INTEGER NOT NULL DEFAULT 0
        CHECK (training_successes >= 0 AND training_successes <= training_executions),
    promoted_from       INTEGER REFERENCES models (id),
    created_at          TEXT    NOT NULL,
    retired_at          TEXT
) STRICT;
-- One active model per (action, mode, object class).
CREATE UNIQUE INDEX models_one_active ON models (action, mode, object_class)
    WHERE retired_at IS NULL;

-- Suitability state P_t per (action, mode, object class): t and, as JSON,
-- the list of [candidate IRI, ln P_t] pairs.
CREATE TABLE suitability_state (
    action       TEXT    NOT NULL,
    mode         TEXT    NOT NULL,
    object_class TEXT    NOT NULL,
    t            INTEGER NOT NULL CHECK (t >= 0),
    log_p        TEXT    NOT NULL CHECK (json_valid(log_p)),
    updated_at   TEXT    NOT NULL,
    PRIMARY KEY (action, mode, object_class)
) STRICT;

-- Outcome counts per (action, mode, object class, model class): a cache of
-- the outcomes table, updated in the same transaction as each insert.
CREATE TABLE pair_counts (
    action       TEXT    NOT NULL,
    mode         TEXT    NOT NULL,
    object_class TEXT    NOT NULL,
    model_class  TEXT    NOT NULL,
    successes    INTEGER NOT NULL DEFAULT 0 CHECK (successes >= 0),
    failures     INTEGER NOT NULL DEFAULT 0 CHECK (failures >= 0),
    PRIMARY KEY (action, mode, object_class, model_class)
) STRICT;

-- Every selection answered (append-only).
CREATE TABLE selections (
    id           INTEGER PRIMARY KEY,
    action       TEXT    NOT NULL,
    mode         TEXT    NOT NULL,
    object_class TEXT    NOT NULL,
    robot_id     TEXT,
    decision     TEXT    NOT NULL CHECK (decision IN ('own_model', 'generalised', 'none')),
    model_id     INTEGER REFERENCES models (id),
    model_class  TEXT,
    t            INTEGER NOT NULL CHECK (t >= 0),
    response     TEXT    NOT NULL CHECK (json_valid(response)),
    created_at   TEXT    NOT NULL,
    CHECK ((decision = 'none') = (model_id IS NULL))
) STRICT;
CREATE INDEX selections_by_object ON selections (action, mode, object_class);

-- Every reported outcome (append-only). A selection accepts one outcome.
CREATE TABLE outcomes (
    id           INTEGER PRIMARY KEY,
    selection_id INTEGER UNIQUE REFERENCES selections (id),
    action       TEXT    NOT NULL,
    mode         TEXT    NOT NULL,
    object_class TEXT    NOT NULL,
    model_class  TEXT    NOT NULL,
    model_id     INTEGER REFERENCES models (id),
    success      INTEGER NOT NULL CHECK (success IN (0, 1)),
    robot_id     TEXT,
    details      TEXT    NOT NULL DEFAULT 'null' CHECK (json_valid(details)),
    created_at   TEXT    NOT NULL
) STRICT;
CREATE INDEX outcomes_by_pair ON outcomes (action, mode, object_class, model_class);
CREATE INDEX outcomes_by_robot ON outcomes (robot_id);

-- Responses remembered for Idempotency-Key retries of outcome reports.
CREATE TABLE idempotency_keys (
    key          TEXT    PRIMARY KEY CHECK (length(key) BETWEEN 1 AND 255),
    request_hash TEXT    NOT NULL,
    outcome_id   INTEGER NOT NULL REFERENCES outcomes (id),
    response     TEXT    NOT NULL CHECK (json_valid(response)),
    created_at   TEXT    NOT NULL
) STRICT;

CREATE TRIGGER selections_append_only_update BEFORE UPDATE ON selections
BEGIN SELECT RAISE(ABORT, 'selections are append-only'); END;
CREATE TRIGGER selections_append_only_delete BEFORE DELETE ON selections
BEGIN SELECT RAISE(ABORT, 'selections are append-only'); END;
CREATE TRIGGER outcomes_append_only_update BEFORE UPDATE ON outcomes
BEGIN SELECT RAISE(ABORT, 'outcomes are append-only'); END;
CREATE TRIGGER outcomes_append_only_delete BEFORE DELETE ON outcomes
BEGIN SELECT RAISE(ABORT, 'outcomes are append-only'); END;

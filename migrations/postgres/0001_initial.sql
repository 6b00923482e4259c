-- suitgraph's schema on PostgreSQL: the SQLite schema (migrations/sqlite)
-- translated, for replicas that share one database.
--
-- Only portable constructs (CockroachDB and YugabyteDB accept them too):
-- sequences, CHECK, partial unique indexes, INSERT ... ON CONFLICT,
-- SELECT ... FOR UPDATE. No advisory locks, no LISTEN/NOTIFY, no triggers
-- in PL/pgSQL: the append-only rule of selections and outcomes is kept by
-- the code (the store has no UPDATE or DELETE for them) and by REVOKE where
-- an operator runs the service as a non-owner role.
--
-- JSON documents are TEXT, not JSONB: a stored response is answered again
-- byte for byte (idempotent retries), and JSONB would reorder its keys.
-- Timestamps are RFC 3339 text, as in SQLite, so both engines share code
-- that compares them.

-- Ids are taken from the sequences before the insert, because the stored
-- response contains its own id.
CREATE SEQUENCE selections_id_seq;
CREATE SEQUENCE outcomes_id_seq;

CREATE TABLE ontologies (
    id                   BIGSERIAL PRIMARY KEY,
    sha256               TEXT    NOT NULL CHECK (length(sha256) = 64),
    format               TEXT    NOT NULL CHECK (format IN ('rdfxml', 'turtle')),
    source               BYTEA   NOT NULL,
    classes              BIGINT  NOT NULL CHECK (classes > 0),
    subclass_edges       BIGINT  NOT NULL CHECK (subclass_edges >= 0),
    max_depth            BIGINT  NOT NULL CHECK (max_depth >= 1),
    multi_parent_classes BIGINT  NOT NULL CHECK (multi_parent_classes >= 0),
    warnings             TEXT    NOT NULL DEFAULT '[]',
    active               BOOLEAN NOT NULL DEFAULT FALSE,
    created_at           TEXT    NOT NULL
);
CREATE UNIQUE INDEX ontologies_one_active ON ontologies (active) WHERE active;

CREATE TABLE actions (
    action     TEXT             PRIMARY KEY CHECK (length(action) BETWEEN 1 AND 200),
    alpha0     DOUBLE PRECISION NOT NULL CHECK (alpha0 > 0),
    beta0      DOUBLE PRECISION NOT NULL CHECK (beta0 > 0),
    tau        DOUBLE PRECISION NOT NULL CHECK (tau BETWEEN 0 AND 1),
    samples    BIGINT           NOT NULL CHECK (samples BETWEEN 1 AND 100000),
    posterior  TEXT             NOT NULL CHECK (posterior IN ('paper', 'conjugate')),
    updated_at TEXT             NOT NULL,
    -- The paper's Beta(alpha0 + N+ - 1, beta0 + N- - 1) is only proper then.
    CHECK (posterior = 'conjugate' OR (alpha0 > 1 AND beta0 > 1))
);

CREATE TABLE models (
    id                  BIGSERIAL PRIMARY KEY,
    action              TEXT   NOT NULL CHECK (length(action) BETWEEN 1 AND 200),
    mode                TEXT   NOT NULL CHECK (length(mode) BETWEEN 1 AND 200),
    object_class        TEXT   NOT NULL,
    name                TEXT   NOT NULL,
    parameters          TEXT   NOT NULL DEFAULT 'null',
    uri                 TEXT,
    training_executions BIGINT NOT NULL DEFAULT 0 CHECK (training_executions >= 0),
    training_successes  BIGINT NOT NULL DEFAULT 0
        CHECK (training_successes >= 0 AND training_successes <= training_executions),
    promoted_from       BIGINT REFERENCES models (id),
    created_at          TEXT   NOT NULL,
    retired_at          TEXT
);
CREATE UNIQUE INDEX models_one_active ON models (action, mode, object_class)
    WHERE retired_at IS NULL;

-- P_t per object. A selection locks its object's row (SELECT ... FOR
-- UPDATE), which serialises the selections of one object across replicas
-- while other objects proceed.
CREATE TABLE suitability_state (
    action       TEXT   NOT NULL,
    mode         TEXT   NOT NULL,
    object_class TEXT   NOT NULL,
    t            BIGINT NOT NULL CHECK (t >= 0),
    log_p        TEXT   NOT NULL,
    updated_at   TEXT   NOT NULL,
    PRIMARY KEY (action, mode, object_class)
);

-- Updated only by INSERT ... ON CONFLICT DO UPDATE SET n = n + excluded.n,
-- never read-modified-written by a replica.
CREATE TABLE pair_counts (
    action       TEXT   NOT NULL,
    mode         TEXT   NOT NULL,
    object_class TEXT   NOT NULL,
    model_class  TEXT   NOT NULL,
    successes    BIGINT NOT NULL DEFAULT 0 CHECK (successes >= 0),
    failures     BIGINT NOT NULL DEFAULT 0 CHECK (failures >= 0),
    PRIMARY KEY (action, mode, object_class, model_class)
);

CREATE TABLE selections (
    id           BIGINT PRIMARY KEY DEFAULT nextval('selections_id_seq'),
    action       TEXT   NOT NULL,
    mode         TEXT   NOT NULL,
    object_class TEXT   NOT NULL,
    robot_id     TEXT,
    decision     TEXT   NOT NULL CHECK (decision IN ('own_model', 'generalised', 'none')),
    model_id     BIGINT REFERENCES models (id),
    model_class  TEXT,
    t            BIGINT NOT NULL CHECK (t >= 0),
    response     TEXT   NOT NULL,
    created_at   TEXT   NOT NULL,
    CHECK ((decision = 'none') = (model_id IS NULL))
);
CREATE INDEX selections_by_object ON selections (action, mode, object_class);
CREATE INDEX selections_by_robot ON selections (robot_id, created_at);

-- A selection accepts one outcome: the UNIQUE on selection_id holds across
-- replicas.
CREATE TABLE outcomes (
    id           BIGINT  PRIMARY KEY DEFAULT nextval('outcomes_id_seq'),
    selection_id BIGINT  UNIQUE REFERENCES selections (id),
    action       TEXT    NOT NULL,
    mode         TEXT    NOT NULL,
    object_class TEXT    NOT NULL,
    model_class  TEXT    NOT NULL,
    model_id     BIGINT  REFERENCES models (id),
    success      BOOLEAN NOT NULL,
    robot_id     TEXT,
    details      TEXT    NOT NULL DEFAULT 'null',
    created_at   TEXT    NOT NULL
);
CREATE INDEX outcomes_by_pair ON outcomes (action, mode, object_class, model_class);
CREATE INDEX outcomes_by_robot_activity ON outcomes (robot_id, success, created_at);

-- The primary key makes a key unique across replicas: a retry that reaches
-- another replica finds the first response here.
CREATE TABLE idempotency_keys (
    key          TEXT   PRIMARY KEY CHECK (length(key) BETWEEN 1 AND 255),
    request_hash TEXT   NOT NULL,
    outcome_id   BIGINT NOT NULL REFERENCES outcomes (id),
    response     TEXT   NOT NULL,
    created_at   TEXT   NOT NULL
);

-- To be bumped in the transaction of every catalog change (models, actions,
-- ontologies), so that a replica sees with one indexed read whether its
-- in-memory catalog is stale. Created with the schema so that the catalog
-- port (not done yet: see README, Running a fleet) needs no migration.
CREATE TABLE catalog_version (
    id      BOOLEAN PRIMARY KEY DEFAULT TRUE CHECK (id),
    version BIGINT  NOT NULL
);
INSERT INTO catalog_version (id, version) VALUES (TRUE, 0);

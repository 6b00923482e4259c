-- Issue 18, finding 6: a re-learned model is a different policy, so its
-- evidence is its own. Pair counts were keyed by class pair, which showed a
-- replacement with its predecessor's record.
--
-- A lineage is a chain of models of one (action, mode, class) whose
-- evidence is one record: a model starts a lineage of its own (its id)
-- unless it replaced its predecessor with "carry_evidence", in which case
-- it continues the predecessor's. Pair counts are kept per lineage, and an
-- outcome counts for the lineage of the model it names, so
--   for every (action, mode, lineage L):
--   the successes and failures of the pair_counts rows of L
--   = the successful and failed outcomes whose model_id has lineage L.
-- Outcomes and selections are not touched: they keep their model_id.
--
-- SQLite cannot add a NOT NULL column that references another row, so
-- lineage is nullable here; every insert writes it (store/sqlite/models.rs)
-- and the UPDATE below fills every existing row.
ALTER TABLE models ADD COLUMN lineage INTEGER REFERENCES models (id);

-- Before this migration the models of one slot shared its counts; they
-- become one lineage, the oldest model's, so that no stored evidence moves.
UPDATE models SET lineage = (
    SELECT MIN(m.id) FROM models m
    WHERE m.action = models.action AND m.mode = models.mode
      AND m.object_class = models.object_class
);

-- The primary key gains the lineage, which SQLite can only do by copying
-- the table. A legacy row goes to the lineage of its model class's slot;
-- a row for a class that never had a model (a direct outcome that named
-- one, before such outcomes were refused) goes to lineage 0, which no
-- model has: it stays stored and exported, and counts for no model.
CREATE TABLE pair_counts_by_lineage (
    action       TEXT    NOT NULL,
    mode         TEXT    NOT NULL,
    object_class TEXT    NOT NULL,
    model_class  TEXT    NOT NULL,
    lineage      INTEGER NOT NULL CHECK (lineage >= 0),
    successes    INTEGER NOT NULL DEFAULT 0 CHECK (successes >= 0),
    failures     INTEGER NOT NULL DEFAULT 0 CHECK (failures >= 0),
    PRIMARY KEY (action, mode, object_class, model_class, lineage)
) STRICT;
INSERT INTO pair_counts_by_lineage
    (action, mode, object_class, model_class, lineage, successes, failures)
SELECT p.action, p.mode, p.object_class, p.model_class,
       COALESCE((SELECT MIN(m.lineage) FROM models m
                 WHERE m.action = p.action AND m.mode = p.mode
                   AND m.object_class = p.model_class), 0),
       p.successes, p.failures
FROM pair_counts p;
DROP TABLE pair_counts;
ALTER TABLE pair_counts_by_lineage RENAME TO pair_counts;

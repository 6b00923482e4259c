-- Issue 18, finding 6: a re-learned model is a different policy, so its
-- evidence is its own (the same change as SQLite's 0006_model_lineage.sql).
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
ALTER TABLE models ADD COLUMN lineage BIGINT REFERENCES models (id);

-- Before this migration the models of one slot shared its counts; they
-- become one lineage, the oldest model's, so that no stored evidence moves.
UPDATE models SET lineage = s.first
FROM (SELECT action, mode, object_class, MIN(id) AS first
      FROM models GROUP BY action, mode, object_class) s
WHERE s.action = models.action AND s.mode = models.mode
  AND s.object_class = models.object_class;
ALTER TABLE models ALTER COLUMN lineage SET NOT NULL;

-- A legacy row goes to the lineage of its model class's slot; a row for a
-- class that never had a model (a direct outcome that named one, before
-- such outcomes were refused) goes to lineage 0, which no model has: it
-- stays stored and exported, and counts for no model.
ALTER TABLE pair_counts ADD COLUMN lineage BIGINT NOT NULL DEFAULT 0
    CHECK (lineage >= 0);
UPDATE pair_counts p SET lineage = s.first
FROM (SELECT action, mode, object_class, MIN(id) AS first
      FROM models GROUP BY action, mode, object_class) s
WHERE s.action = p.action AND s.mode = p.mode AND s.object_class = p.model_class;
ALTER TABLE pair_counts ALTER COLUMN lineage DROP DEFAULT;
ALTER TABLE pair_counts DROP CONSTRAINT pair_counts_pkey,
    ADD PRIMARY KEY (action, mode, object_class, model_class, lineage);

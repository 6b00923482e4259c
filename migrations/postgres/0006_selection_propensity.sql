-- Issue 20: every selection records its propensity, the probability that
-- its policy makes the choice it made given what it chose from, and how
-- that probability was obtained ('exact', or 'estimated:<how>'), so that
-- the log alone can estimate what another policy would have scored
-- (suitgraph evaluate --from-log; the method is in docs/off-policy.md).
-- The same columns as SQLite's 0007_selection_propensity.sql.
--
-- Rows stored before this have neither: NULL, which the views show as null
-- and the off-policy evaluation skips and counts. A selection has both or
-- neither. Columns without a default are added without rewriting the table.
ALTER TABLE selections
    ADD COLUMN propensity DOUBLE PRECISION
        CHECK (propensity BETWEEN 0 AND 1),
    ADD COLUMN propensity_method TEXT
        CHECK (propensity_method = 'exact' OR propensity_method LIKE 'estimated:%'),
    ADD CONSTRAINT selections_propensity_with_method
        CHECK ((propensity IS NULL) = (propensity_method IS NULL));

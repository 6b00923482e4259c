-- Issue 12: the selection policy is a per-action setting, and every
-- selection records the policy that made it (the same columns as SQLite's
-- 0003_selection_policy.sql).
--
-- Existing actions and selections all ran the paper's Algorithm 1, so
-- 'paper' is the truthful default for the rows already stored, and the
-- default that keeps Table II reproduced for actions set without a policy.
--
-- actions.similarity_weight is the w of Thompson's θ · s^w: present exactly
-- when the policy is 'thompson' (a weight stored with 'paper' would be a
-- setting that silently does nothing). The range is Policy's: w in [0, 10].
ALTER TABLE actions
    ADD COLUMN policy TEXT NOT NULL DEFAULT 'paper'
        CHECK (policy IN ('paper', 'thompson')),
    ADD COLUMN similarity_weight DOUBLE PRECISION
        CHECK (similarity_weight BETWEEN 0 AND 10),
    ADD CONSTRAINT actions_weight_only_with_thompson
        CHECK ((policy = 'thompson') = (similarity_weight IS NOT NULL));

-- The policy in its text form ('paper' or 'thompson:w=W'), so that a
-- selection says how it was made even after the action's setting changed.
-- A constant default adds the column without rewriting the table.
ALTER TABLE selections
    ADD COLUMN policy TEXT NOT NULL DEFAULT 'paper'
        CHECK (policy = 'paper' OR policy LIKE 'thompson:w=%');

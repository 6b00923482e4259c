-- Issue 12: the selection policy is a per-action setting, and every
-- selection records the policy that made it.
--
-- Existing actions and selections all ran the paper's Algorithm 1, so
-- 'paper' is the truthful default for the rows already stored, and the
-- default that keeps Table II reproduced for actions set without a policy.
--
-- actions.similarity_weight is the w of Thompson's θ · s^w: present exactly
-- when the policy is 'thompson' (a weight stored with 'paper' would be a
-- setting that silently does nothing). The range is Policy's: w in [0, 10].
ALTER TABLE actions ADD COLUMN policy TEXT NOT NULL DEFAULT 'paper'
    CHECK (policy IN ('paper', 'thompson'));
ALTER TABLE actions ADD COLUMN similarity_weight REAL
    CHECK (similarity_weight BETWEEN 0 AND 10)
    CHECK ((policy = 'thompson') = (similarity_weight IS NOT NULL));

-- The policy in its text form ('paper' or 'thompson:w=W'), so that a
-- selection says how it was made even after the action's setting changed.
-- The append-only triggers are not involved: ADD COLUMN updates no row.
ALTER TABLE selections ADD COLUMN policy TEXT NOT NULL DEFAULT 'paper'
    CHECK (policy = 'paper' OR policy LIKE 'thompson:w=%');

//! Per-action hyperparameters.

use sqlx::SqliteConnection;

use super::{StoreError, now};
use crate::store::catalog::ActionRecord;
use crate::store::rows::ActionRow;
use crate::suitability::{Hyperparameters, Policy};

/// Creates or replaces an action's hyperparameters and policy.
#[tracing::instrument(skip(conn, hyper))]
pub async fn put_action(
    conn: &mut SqliteConnection,
    action: &str,
    hyper: &Hyperparameters,
    policy: Policy,
) -> Result<ActionRecord, StoreError> {
    let row: ActionRow = sqlx::query_as(
        "INSERT INTO actions (action, alpha0, beta0, tau, samples, posterior, policy, \
         similarity_weight, updated_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?) \
         ON CONFLICT (action) DO UPDATE SET alpha0 = excluded.alpha0, beta0 = excluded.beta0, \
         tau = excluded.tau, samples = excluded.samples, posterior = excluded.posterior, \
         policy = excluded.policy, similarity_weight = excluded.similarity_weight, \
         updated_at = excluded.updated_at \
         RETURNING action, alpha0, beta0, tau, samples, posterior, policy, similarity_weight, \
         updated_at",
    )
    .bind(action)
    .bind(hyper.alpha0())
    .bind(hyper.beta0())
    .bind(hyper.tau())
    .bind(i64::from(hyper.samples()))
    .bind(hyper.posterior_form().as_str())
    .bind(policy.kind().as_str())
    .bind(policy.similarity_weight())
    .bind(now())
    .fetch_one(&mut *conn)
    .await?;
    row.try_into()
}

/// Every action with stored hyperparameters, by name.
#[tracing::instrument(skip_all)]
pub async fn list_actions(conn: &mut SqliteConnection) -> Result<Vec<ActionRecord>, StoreError> {
    let rows: Vec<ActionRow> = sqlx::query_as(
        "SELECT action, alpha0, beta0, tau, samples, posterior, policy, similarity_weight, \
         updated_at FROM actions ORDER BY action",
    )
    .fetch_all(&mut *conn)
    .await?;
    rows.into_iter().map(ActionRecord::try_from).collect()
}

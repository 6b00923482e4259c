//! Per-action hyperparameters.

use sqlx::{FromRow, SqliteConnection};

use super::{StoreError, now};
use crate::store::catalog::ActionRecord;
use crate::suitability::{Hyperparameters, Policy, PolicyKind, PosteriorForm};

#[derive(FromRow)]
struct ActionRow {
    action: String,
    alpha0: f64,
    beta0: f64,
    tau: f64,
    samples: i64,
    posterior: String,
    policy: String,
    similarity_weight: Option<f64>,
    updated_at: String,
}

impl TryFrom<ActionRow> for ActionRecord {
    type Error = StoreError;
    fn try_from(r: ActionRow) -> Result<Self, StoreError> {
        let corrupt = |e: crate::suitability::SuitabilityError| {
            StoreError::Corrupt(format!("actions row '{}': {e}", r.action))
        };
        let form: PosteriorForm = r.posterior.parse().map_err(corrupt)?;
        let samples = u64::try_from(r.samples).unwrap_or(0);
        let hyper =
            Hyperparameters::new(r.alpha0, r.beta0, r.tau, samples, form).map_err(corrupt)?;
        let kind: PolicyKind = r.policy.parse().map_err(corrupt)?;
        let policy = Policy::from_parts(kind, r.similarity_weight).map_err(corrupt)?;
        Ok(ActionRecord {
            action: r.action,
            hyper,
            policy,
            updated_at: r.updated_at,
        })
    }
}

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

//! Setting an action's hyperparameters.

use std::sync::Arc;

use super::{Service, ServiceError};
use crate::catalog::Catalog;
use crate::store::ActionRecord;
use crate::suitability::{Hyperparameters, Policy};

impl Service {
    /// Stores an action's hyperparameters and policy; later selections and
    /// reads use them.
    pub async fn put_action(
        &self,
        action: &str,
        hyper: Hyperparameters,
        policy: Policy,
    ) -> Result<ActionRecord, ServiceError> {
        let record = self
            .change(async |tx, current| -> Result<_, ServiceError> {
                let record = tx.put_action(action, &hyper, policy).await?;
                let models = tx.active_models().await?;
                let actions = tx.actions().await?;
                let next = Catalog::new(Arc::clone(&current.ontology), models, actions);
                Ok((record, next))
            })
            .await?;
        tracing::info!(action = %record.action, policy = %record.policy, "action settings stored");
        Ok(record)
    }
}

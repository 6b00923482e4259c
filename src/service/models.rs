//! Registering, replacing and retiring execution models, and reading them.

use std::sync::Arc;

use super::{Service, ServiceError, resolve};
use crate::catalog::Catalog;
use crate::store::{Inserted, ModelRecord, NewModel};

/// A model to register; names are already validated, the class is a
/// reference (IRI or unique local name) into the active taxonomy.
#[derive(Debug, Clone)]
pub struct Registration {
    pub action: String,
    pub mode: String,
    pub object_class: String,
    pub name: String,
    pub parameters: serde_json::Value,
    pub uri: Option<String>,
    pub training_executions: i64,
    pub training_successes: i64,
    /// Retire the class's current model instead of refusing.
    pub replace: bool,
}

/// A registered model, the one it replaced, and the catalog its class was
/// resolved in.
#[derive(Debug, Clone)]
pub struct Registered {
    pub model: ModelRecord,
    pub retired: Option<i64>,
    pub catalog: Arc<Catalog>,
}

impl Service {
    /// Registers a model for (action, mode, class). The slot must be vacant
    /// (a conflict names its model) unless `replace` retires that model.
    pub async fn register_model(&self, r: Registration) -> Result<Registered, ServiceError> {
        let registered = self
            .change(async |tx, catalog| -> Result<_, ServiceError> {
                let t = catalog.taxonomy();
                let class = resolve(&catalog, "object_class", &r.object_class)?;
                let iri = t.iri(class).to_string();
                let new = NewModel {
                    action: r.action,
                    mode: r.mode,
                    object_class: iri,
                    name: r.name,
                    parameters: r.parameters,
                    uri: r.uri,
                    training_executions: r.training_executions,
                    training_successes: r.training_successes,
                    promoted_from: None,
                };
                let (model, retired) = match tx.insert_model(&new, r.replace).await? {
                    Inserted::Model { model, retired } => (model, retired),
                    Inserted::Occupied(m) => {
                        return Err(ServiceError::Conflict(format!(
                            "model {} ('{}') is already active for action '{}', mode '{}' and \
                             class {}; send \"replace\": true to retire it",
                            m.id, m.name, new.action, new.mode, new.object_class
                        )));
                    }
                };
                let next = catalog.with_model(model.clone(), retired);
                Ok((
                    Registered {
                        model,
                        retired,
                        catalog,
                    },
                    next,
                ))
            })
            .await?;
        tracing::info!(
            id = registered.model.id,
            retired = registered.retired,
            object_class = %registered.model.object_class,
            "model registered"
        );
        Ok(registered)
    }

    /// Retires a model: it is never selected again, and it and its outcomes
    /// are kept. Retiring a retired model changes nothing.
    pub async fn retire_model(&self, id: i64) -> Result<(ModelRecord, Arc<Catalog>), ServiceError> {
        let retired = self
            .change(async |tx, catalog| -> Result<_, ServiceError> {
                let model = tx
                    .retire_model(id)
                    .await?
                    .ok_or_else(|| ServiceError::NotFound(format!("no model with id {id}")))?;
                let next = catalog.without_model(&model);
                Ok(((model, catalog), next))
            })
            .await?;
        tracing::info!(id, "model retired");
        Ok(retired)
    }

    /// One model, active or retired.
    pub async fn model(&self, id: i64) -> Result<ModelRecord, ServiceError> {
        self.store
            .get_model(id)
            .await?
            .ok_or_else(|| ServiceError::NotFound(format!("no model with id {id}")))
    }
}

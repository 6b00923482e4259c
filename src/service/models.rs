//! Registering, replacing and retiring execution models, and reading them.

use std::sync::Arc;

use super::catalog::ChangeTx;
use super::{Service, ServiceError, resolve};
use crate::catalog::Catalog;
use crate::store::{Inserted, ModelRecord, NewModel, ObjectKey};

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
    /// With `replace`: the new model keeps the evidence of the one it
    /// retires (same lineage). Without, it starts from the prior.
    pub carry_evidence: bool,
}

/// A registered model, the one it replaced, and the catalog its class was
/// resolved in.
#[derive(Debug, Clone)]
pub struct Registered {
    pub model: ModelRecord,
    pub retired: Option<i64>,
    /// P_t rows of other objects from which the replaced model's class was
    /// dropped (a replacement without `carry_evidence`).
    pub states_reset: u64,
    pub catalog: Arc<Catalog>,
}

/// P_t rows read per page when a replacement drops its class from them.
const STATES_PAGE: i64 = 1000;

impl Service {
    /// Registers a model for (action, mode, class). The slot must be vacant
    /// (a conflict names its model) unless `replace` retires that model.
    ///
    /// A replacement is a different policy: it starts from the prior (a
    /// lineage of its own), and the replaced class is dropped from every
    /// other object's P_t of (action, mode), so that the next selection
    /// takes it in as it takes in any model that joins C_o, rather than
    /// with the weight the predecessor's record earned. With
    /// `carry_evidence` it continues the predecessor's lineage and P_t stays.
    pub async fn register_model(&self, r: Registration) -> Result<Registered, ServiceError> {
        if r.carry_evidence && !r.replace {
            return Err(ServiceError::Invalid(
                "'carry_evidence' keeps the evidence of the model a replacement retires; it \
                 needs \"replace\": true"
                    .into(),
            ));
        }
        let registered = self
            .change(async |tx, catalog| -> Result<_, ServiceError> {
                let t = catalog.taxonomy();
                let class = resolve(&catalog, "object_class", &r.object_class)?;
                let iri = t.iri(class).to_string();
                if r.carry_evidence && tx.active_model(&r.action, &r.mode, &iri).await?.is_none() {
                    return Err(ServiceError::Conflict(format!(
                        "'carry_evidence': class {iri} has no active model for action '{}', \
                         mode '{}' whose evidence could be carried",
                        r.action, r.mode
                    )));
                }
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
                    carry_evidence: r.carry_evidence,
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
                let states_reset = if retired.is_some() && !r.carry_evidence {
                    drop_from_states(tx, &model.action, &model.mode, &model.object_class).await?
                } else {
                    0
                };
                let next = catalog.with_model(model.clone(), retired);
                Ok((
                    Registered {
                        model,
                        retired,
                        states_reset,
                        catalog,
                    },
                    next,
                ))
            })
            .await?;
        tracing::info!(
            id = registered.model.id,
            retired = registered.retired,
            lineage = registered.model.lineage,
            states_reset = registered.states_reset,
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

/// Drops `class` from every P_t of (action, mode), page by page in key
/// order; how many rows changed.
async fn drop_from_states(
    tx: &mut ChangeTx,
    action: &str,
    mode: &str,
    class: &str,
) -> Result<u64, ServiceError> {
    // The empty class sorts before every stored one of the group.
    let mut after = ObjectKey {
        action: action.to_string(),
        mode: mode.to_string(),
        object_class: String::new(),
    };
    let mut changed = 0;
    loop {
        let page = tx.states_page(Some(&after), STATES_PAGE).await?;
        let full = page.len() == STATES_PAGE as usize;
        let mut past_group = false;
        for (key, state) in &page {
            if key.action != action || key.mode != mode {
                past_group = true;
                break;
            }
            if let Some(next) = state.without(class) {
                tx.put_state(key, &next).await?;
                changed += 1;
            }
        }
        match page.into_iter().last() {
            Some((key, _)) if full && !past_group => after = key,
            _ => return Ok(changed),
        }
    }
}

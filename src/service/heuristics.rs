//! The paper's two heuristics (Section IV-B) on exact posterior means, as
//! read views over the catalog and the pair counts.

use std::collections::HashMap;
use std::sync::Arc;

use super::actions::{require_action, require_mode};
pub use super::answer::{Assessed, SiblingCheck};
use super::explain;
use super::{Service, ServiceError, resolve};
use crate::catalog::{Catalog, ModelGroup};
use crate::ontology::ClassId;
use crate::store::ByLineage;
use crate::suitability::{
    BetaParams, Counts, Generalisation, Hyperparameters, Specification, generalisation,
    specification,
};

/// C_o of `o` in `group`, each member with the Beta of its model used on o.
/// `counts` maps a model class IRI and a lineage to their counts on o; each
/// member is judged on its active model's lineage only.
pub fn assess_cluster(
    catalog: &Catalog,
    group: &ModelGroup,
    hyper: &Hyperparameters,
    o: ClassId,
    mut counts: impl FnMut(&str, i64) -> Counts,
) -> Vec<Assessed> {
    let t = catalog.taxonomy();
    t.cluster(o, &group.classes)
        .into_iter()
        .filter_map(|member| {
            let model = group.model(member.class)?;
            let c = counts(t.iri(member.class), model.lineage);
            Some(Assessed {
                member,
                model_id: model.id,
                counts: c,
                beta: hyper.posterior(c),
            })
        })
        .collect()
}

/// The generalisation heuristic for the model of `o`.
#[derive(Debug, Clone)]
pub struct GeneralisationCheck {
    /// The catalog the check ran on (its taxonomy names the classes).
    pub catalog: Arc<Catalog>,
    pub action: String,
    pub mode: String,
    pub o: ClassId,
    pub model_id: i64,
    pub parents: Vec<ClassId>,
    pub tau: f64,
    pub verdict: Generalisation,
    /// Every sibling of o in the taxonomy, by IRI.
    pub siblings: Vec<SiblingCheck>,
    /// One sentence for a person: the verdict and the sibling that decides.
    pub explanation: String,
}

/// Computes the generalisation heuristic for model `model_id` of `o` (of
/// `lineage`) from the counts of that model class on each object (keyed by
/// object IRI), that lineage's only.
pub fn assess_generalisation(
    catalog: Arc<Catalog>,
    action: &str,
    mode: &str,
    o: ClassId,
    (model_id, lineage): (i64, i64),
    counts: &HashMap<String, ByLineage>,
) -> GeneralisationCheck {
    let t = catalog.taxonomy();
    let hyper = catalog.hyper(action);
    let tau = hyper.tau();
    let mut siblings = t.siblings(o);
    siblings.sort_unstable_by(|&a, &b| t.iri(a).cmp(t.iri(b)));
    let per_sibling: Vec<(ClassId, Counts, BetaParams)> = siblings
        .iter()
        .map(|&s| {
            let c = counts
                .get(t.iri(s))
                .map_or_else(Counts::default, |p| p.of(lineage));
            (s, c, hyper.posterior(c))
        })
        .collect();
    let betas: Vec<BetaParams> = per_sibling.iter().map(|x| x.2).collect();
    let verdict = generalisation(&betas, tau);
    let siblings: Vec<SiblingCheck> = per_sibling
        .iter()
        .zip(&verdict.meets)
        .map(|(&(class, counts, beta), &meets)| SiblingCheck {
            class,
            counts,
            beta,
            meets,
        })
        .collect();
    let parents = t.parents(o).to_vec();
    let explanation = explain::generalisation(t, o, &parents, verdict.reason, &siblings, tau);
    GeneralisationCheck {
        explanation,
        action: action.to_string(),
        mode: mode.to_string(),
        o,
        model_id,
        parents,
        tau,
        verdict,
        siblings,
        catalog,
    }
}

/// The specification heuristic for one object class.
#[derive(Debug, Clone)]
pub struct SpecificationCheck {
    pub catalog: Arc<Catalog>,
    pub o: ClassId,
    /// o's own active model, if it has one.
    pub own_model: Option<i64>,
    pub tau: f64,
    /// The heuristic on C_o; meaningless when o has its own model.
    pub verdict: Specification,
    /// The members of C_o with a model.
    pub candidates: Vec<Assessed>,
    /// One sentence for a person: the verdict and the candidate that decides.
    pub explanation: String,
}

impl Service {
    /// Generalisation heuristic for the active model of `model_class`, or
    /// for model `model_id` of that class (active or retired), each judged
    /// on its own lineage's record.
    pub async fn generalisation_check(
        &self,
        action: &str,
        mode: &str,
        model_class: &str,
        model_id: Option<i64>,
    ) -> Result<GeneralisationCheck, ServiceError> {
        let catalog = self.knowledge.snapshot();
        require_action(&catalog, action)?;
        require_mode(&catalog, action, mode)?;
        let o = resolve(&catalog, "model_class", model_class)?;
        let model = match model_id {
            None => {
                let m = catalog
                    .group(action, mode)
                    .model(o)
                    .ok_or_else(|| no_model(&catalog, o, action, mode))?;
                (m.id, m.lineage)
            }
            Some(id) => {
                let m = self
                    .store
                    .get_model(id)
                    .await?
                    .ok_or_else(|| ServiceError::NotFound(format!("no model with id {id}")))?;
                let iri = catalog.taxonomy().iri(o);
                if m.action != action || m.mode != mode || m.object_class != iri {
                    return Err(ServiceError::Invalid(format!(
                        "model {id} is for action '{}', mode '{}' and class {}, not '{action}', \
                         '{mode}' and {iri}",
                        m.action, m.mode, m.object_class
                    )));
                }
                (m.id, m.lineage)
            }
        };
        let counts = self
            .store
            .model_class_counts(action, mode, catalog.taxonomy().iri(o))
            .await?;
        Ok(assess_generalisation(
            catalog, action, mode, o, model, &counts,
        ))
    }

    /// Specification heuristic for `object_class`.
    pub async fn specification_check(
        &self,
        action: &str,
        mode: &str,
        object_class: &str,
    ) -> Result<SpecificationCheck, ServiceError> {
        let catalog = self.knowledge.snapshot();
        require_action(&catalog, action)?;
        require_mode(&catalog, action, mode)?;
        let o = resolve(&catalog, "object_class", object_class)?;
        let hyper = catalog.hyper(action);
        let tau = hyper.tau();
        let counts = self
            .store
            .object_counts(action, mode, catalog.taxonomy().iri(o))
            .await?;
        let group = catalog.group(action, mode);
        let candidates = assess_cluster(&catalog, group, &hyper, o, |m, lineage| {
            counts
                .get(m)
                .map_or_else(Counts::default, |p| p.of(lineage))
        });
        let own_model = group.model(o).map(|m| m.id);
        let betas: Vec<BetaParams> = candidates.iter().map(|a| a.beta).collect();
        let verdict = specification(&betas, tau);
        let explanation = explain::specification(
            catalog.taxonomy(),
            o,
            own_model.is_some(),
            verdict.reason,
            &candidates,
            tau,
        );
        Ok(SpecificationCheck {
            explanation,
            catalog,
            o,
            own_model,
            tau,
            verdict,
            candidates,
        })
    }
}

fn no_model(catalog: &Catalog, o: ClassId, action: &str, mode: &str) -> ServiceError {
    ServiceError::NotFound(format!(
        "class {} has no active model for action '{action}', mode '{mode}'",
        catalog.taxonomy().iri(o),
    ))
}

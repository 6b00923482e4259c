//! `GET /v1/taxonomy`: the class hierarchy as one document, so a dashboard
//! draws the tree with one request instead of one per class. With an
//! action, each class also carries its standing for that action and mode.

use std::collections::HashMap;

use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::classes::resolve;
use super::heuristics::{assess_cluster, specify};
use super::{ApiError, ApiJson, ApiQuery, Name, SharedState};
use crate::catalog::Catalog;
use crate::ontology::ClassId;
use crate::store;
use crate::suitability::{BetaParams, Counts, best_generalising};

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new().routes(routes!(taxonomy))
}

/// Deepest `depth` accepted; no ontology this service loads is deeper.
const MAX_DEPTH: u32 = 1000;

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TaxonomyQuery {
    /// The class to start from (IRI or unique local name; default owl:Thing).
    #[param(value_type = Option<super::contract::ClassRefSchema>)]
    pub root: Option<String>,
    /// Levels below the root to include, 0 to 1000 (default: all).
    #[param(minimum = 0, maximum = 1000)]
    pub depth: Option<u32>,
    /// With an action, each class carries its `status` for it.
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub action: Option<String>,
    /// Qualitative mode (default `default`); only with `action` (422 without).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
}

/// The standing of a class for an action and mode.
#[derive(Debug, Serialize, ToSchema)]
pub struct ClassStatus {
    /// `own_model` (the class has its own model), `generalised` (a model of
    /// C_o reaches tau), `new_model_needed` (the specification heuristic),
    /// `undecided` (candidates with outcomes, none decisive yet) or
    /// `no_experience` (no outcome of any candidate on this class).
    pub kind: String,
    /// The model used: o's own, or the best generalising candidate's.
    pub model_id: Option<i64>,
    /// The local name of the best candidate when `generalised`.
    pub best: Option<String>,
    /// The exact posterior mean of the best candidate when `generalised`.
    pub mean: Option<f64>,
}

/// One class of the tree. A class with several parents is listed once and
/// appears in the `children` of each parent.
#[derive(Debug, Serialize, ToSchema)]
pub struct TaxonomyNode {
    pub iri: String,
    pub name: String,
    pub label: Option<String>,
    /// owl:Thing has depth 1.
    pub depth: u32,
    /// Indexes into `nodes`.
    pub children: Vec<usize>,
    /// The class has children below the depth limit that are not included.
    pub truncated: bool,
    pub status: Option<ClassStatus>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct TaxonomyDto {
    /// Index of the root in `nodes` (always 0).
    pub root: usize,
    pub nodes: Vec<TaxonomyNode>,
    pub action: Option<String>,
    pub mode: Option<String>,
    pub tau: Option<f64>,
}

/// The class hierarchy from a root, breadth first, as one document.
#[utoipa::path(
    get,
    path = "/v1/taxonomy",
    tag = "classes",
    params(TaxonomyQuery),
    responses(
        (status = 200, body = TaxonomyDto),
        (status = 400, body = super::Problem),
        (status = 404, body = super::Problem),
        (status = 422, body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn taxonomy(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<TaxonomyQuery>,
) -> Result<ApiJson<TaxonomyDto>, ApiError> {
    let depth = q.depth.unwrap_or(MAX_DEPTH);
    if depth > MAX_DEPTH {
        return Err(ApiError::unprocessable(format!(
            "'depth' must be 0 to {MAX_DEPTH}, got {depth}"
        )));
    }
    if q.mode.is_some() && q.action.is_none() {
        return Err(ApiError::unprocessable("'mode' needs 'action'"));
    }
    let group = match &q.action {
        Some(a) => Some((Name::parse("action", a)?, Name::mode(q.mode.as_deref())?)),
        None => None,
    };
    let catalog = state.knowledge.snapshot();
    let t = catalog.taxonomy();
    let root = match q.root.as_deref() {
        Some(r) => resolve(&catalog, "root", r)?,
        None => t.root(),
    };
    let counts = match &group {
        Some((a, m)) => {
            let mut conn = state.store.read().await?;
            Some(store::pair_counts_for_group(&mut conn, a.as_str(), m.as_str()).await?)
        }
        None => None,
    };

    // Breadth first, so each class is listed at its shortest distance from
    // the root and the depth limit cuts whole levels.
    let mut index: HashMap<ClassId, usize> = HashMap::new();
    let mut order: Vec<(ClassId, u32)> = vec![(root, 0)];
    index.insert(root, 0);
    let mut next = 0;
    while next < order.len() {
        let (c, level) = order[next];
        next += 1;
        if level >= depth {
            continue;
        }
        for &child in t.children(c) {
            if let std::collections::hash_map::Entry::Vacant(e) = index.entry(child) {
                e.insert(order.len());
                order.push((child, level + 1));
            }
        }
    }
    let tau = group.as_ref().map(|(a, _)| catalog.hyper(a.as_str()).tau());
    let nodes = order
        .iter()
        .map(|&(c, _)| {
            let kids = t.children(c);
            let children: Vec<usize> = kids.iter().filter_map(|k| index.get(k).copied()).collect();
            TaxonomyNode {
                iri: t.iri(c).to_string(),
                name: t.name(c).to_string(),
                label: t.label(c).map(str::to_string),
                depth: t.depth(c),
                truncated: children.len() < kids.len(),
                children,
                status: match (&group, &counts) {
                    (Some((a, m)), Some(counts)) => {
                        Some(status(&catalog, a.as_str(), m.as_str(), c, counts))
                    }
                    _ => None,
                },
            }
        })
        .collect();
    Ok(ApiJson(TaxonomyDto {
        root: 0,
        nodes,
        action: group.as_ref().map(|(a, _)| a.as_str().to_string()),
        mode: group.as_ref().map(|(_, m)| m.as_str().to_string()),
        tau,
    }))
}

fn status(
    catalog: &Catalog,
    action: &str,
    mode: &str,
    o: ClassId,
    counts: &HashMap<(String, String), Counts>,
) -> ClassStatus {
    let t = catalog.taxonomy();
    let group = catalog.group(action, mode);
    if let Some(own) = group.model(o) {
        return ClassStatus {
            kind: "own_model".into(),
            model_id: Some(own.id),
            best: None,
            mean: None,
        };
    }
    let hyper = catalog.hyper(action);
    let tau = hyper.tau();
    let mut key = (t.iri(o).to_string(), String::new());
    let assessed = assess_cluster(catalog, group, &hyper, o, |m| {
        key.1.clear();
        key.1.push_str(m);
        counts.get(&key).copied().unwrap_or_default()
    });
    let betas: Vec<BetaParams> = assessed.iter().map(|a| a.beta).collect();
    if let Some(i) = best_generalising(&betas, tau) {
        return ClassStatus {
            kind: "generalised".into(),
            model_id: Some(assessed[i].model_id),
            best: Some(t.name(assessed[i].member.class).to_string()),
            mean: Some(betas[i].mean()),
        };
    }
    let (needed, _) = specify(false, &assessed, tau);
    let experienced = assessed
        .iter()
        .any(|a| a.counts.successes + a.counts.failures > 0);
    let kind = if needed {
        "new_model_needed"
    } else if experienced {
        "undecided"
    } else {
        "no_experience"
    };
    ClassStatus {
        kind: kind.into(),
        model_id: None,
        best: None,
        mean: None,
    }
}

//! `GET /v1/taxonomy`: the class hierarchy as one document, so a dashboard
//! draws the tree with one request instead of one per class. With an
//! action, each class also carries its standing for that action and mode.

use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::{ApiError, ApiJson, ApiQuery, Name, SharedState};
use crate::ontology::Taxonomy;
use crate::service::views::ClassStatus as Status;
use crate::store::GroupKey;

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

/// Which of the standings a class is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum StatusKind {
    OwnModel,
    Generalised,
    NewModelNeeded,
    Undecided,
    NoExperience,
}

/// The standing of a class for an action and mode.
#[derive(Debug, Serialize, ToSchema)]
pub struct ClassStatus {
    /// `own_model` (the class has its own model), `generalised` (a model of
    /// C_o reaches tau), `new_model_needed` (the specification heuristic),
    /// `undecided` (candidates with outcomes, none decisive yet) or
    /// `no_experience` (no outcome of any candidate on this class).
    pub kind: StatusKind,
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
        Some(a) => Some(GroupKey {
            action: Name::parse("action", a)?.as_str().to_string(),
            mode: Name::mode(q.mode.as_deref())?.as_str().to_string(),
        }),
        None => None,
    };
    let view = state
        .service
        .taxonomy(q.root.as_deref(), depth, group)
        .await?;
    let t = view.catalog.taxonomy();
    let nodes = view
        .entries
        .iter()
        .map(|e| {
            let c = e.class;
            TaxonomyNode {
                iri: t.iri(c).to_string(),
                name: t.name(c).to_string(),
                label: t.label(c).map(str::to_string),
                depth: t.depth(c),
                children: e.children.clone(),
                truncated: e.truncated,
                status: e.status.as_ref().map(|s| ClassStatus::new(t, s)),
            }
        })
        .collect();
    let (action, mode, tau) = match view.group {
        Some((g, tau)) => (Some(g.action), Some(g.mode), Some(tau)),
        None => (None, None, None),
    };
    Ok(ApiJson(TaxonomyDto {
        root: 0,
        nodes,
        action,
        mode,
        tau,
    }))
}

impl ClassStatus {
    fn new(t: &Taxonomy, s: &Status) -> Self {
        let (kind, model_id, best, mean) = match s {
            Status::OwnModel { model_id } => (StatusKind::OwnModel, Some(*model_id), None, None),
            Status::Generalised {
                model_id,
                best,
                mean,
            } => (
                StatusKind::Generalised,
                Some(*model_id),
                Some(t.name(*best).to_string()),
                Some(*mean),
            ),
            Status::NewModelNeeded => (StatusKind::NewModelNeeded, None, None, None),
            Status::Undecided => (StatusKind::Undecided, None, None, None),
            Status::NoExperience => (StatusKind::NoExperience, None, None, None),
        };
        ClassStatus {
            kind,
            model_id,
            best,
            mean,
        }
    }
}

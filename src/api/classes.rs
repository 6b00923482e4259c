use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::CandidateCore;
use super::extract::{KeyListParams, Page};
use super::{ApiError, ApiJson, ApiPath, ApiQuery, ClassDto, Name, SharedState};
use crate::catalog::Catalog;
use crate::ontology::ClassId;

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(list_classes))
        .routes(routes!(get_class))
        .routes(routes!(similarity))
        .routes(routes!(cluster))
}

/// Resolves a class reference (IRI or unique local name) in the catalog's taxonomy.
pub fn resolve(catalog: &Catalog, field: &str, reference: &str) -> Result<ClassId, ApiError> {
    if reference.is_empty() {
        return Err(ApiError::unprocessable(format!(
            "'{field}' must name a class"
        )));
    }
    Ok(catalog.taxonomy().lookup(reference)?)
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListClassesQuery {
    /// Case-insensitive substring of the local name, IRI or label.
    pub search: Option<String>,
}

/// Classes of the active ontology, ordered by IRI.
#[utoipa::path(
    get,
    path = "/v1/classes",
    tag = "classes",
    params(ListClassesQuery, KeyListParams),
    responses((status = 200, body = Page<ClassDto>), (status = 400, body = super::Problem))
)]
#[tracing::instrument(skip_all)]
async fn list_classes(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<ListClassesQuery>,
    ApiQuery(list): ApiQuery<KeyListParams>,
) -> Result<ApiJson<Page<ClassDto>>, ApiError> {
    let limit = usize::try_from(list.limit()?).unwrap_or(usize::MAX);
    let after = list.after()?;
    let catalog = state.knowledge.snapshot();
    let t = catalog.taxonomy();
    let needle = q.search.as_deref().map(str::to_lowercase);
    let matches = |c: ClassId| match &needle {
        None => true,
        Some(n) => {
            t.iri(c).to_lowercase().contains(n)
                || t.label(c).is_some_and(|l| l.to_lowercase().contains(n))
        }
    };
    let mut hits: Vec<ClassId> = t
        .classes()
        .filter(|&c| after.as_deref().is_none_or(|a| t.iri(c) > a) && matches(c))
        .collect();
    hits.sort_unstable_by(|&a, &b| t.iri(a).cmp(t.iri(b)));
    Ok(ApiJson(Page::of_keys(
        hits,
        limit,
        |&c| t.iri(c),
        |&c| ClassDto::new(t, c),
    )))
}

/// A class with its place in the hierarchy.
#[derive(Debug, Serialize, ToSchema)]
pub struct ClassDetail {
    pub iri: String,
    pub name: String,
    pub label: Option<String>,
    /// owl:Thing has depth 1; a class is one deeper than its deepest parent.
    pub depth: u32,
    pub parents: Vec<ClassDto>,
    pub children: Vec<ClassDto>,
    /// Every ancestor up to owl:Thing, nearest first.
    pub ancestors: Vec<ClassDto>,
}

/// One class by IRI (percent-encoded once) or unique local name.
#[utoipa::path(
    get,
    path = "/v1/classes/{class}",
    tag = "classes",
    params(("class" = super::contract::ClassRefSchema, Path, description = "IRI (percent-encoded) or unique local name")),
    responses(
        (status = 200, body = ClassDetail),
        (status = 404, description = "Unknown class; `suggestions` lists close names", body = super::Problem),
        (status = 422, description = "Ambiguous local name; `iris` lists the candidates", body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn get_class(
    State(state): State<SharedState>,
    ApiPath(class): ApiPath<String>,
) -> Result<ApiJson<ClassDetail>, ApiError> {
    let catalog = state.knowledge.snapshot();
    let t = catalog.taxonomy();
    let c = resolve(&catalog, "class", &class)?;
    let dtos = |ids: &[ClassId]| ids.iter().map(|&x| ClassDto::new(t, x)).collect::<Vec<_>>();
    let mut ancestors: Vec<(u32, ClassId)> = t
        .ancestors(c)
        .iter()
        .filter(|(a, _)| *a != c)
        .map(|&(a, d)| (d, a))
        .collect();
    ancestors.sort_unstable_by(|x, y| x.0.cmp(&y.0).then_with(|| t.iri(x.1).cmp(t.iri(y.1))));
    Ok(ApiJson(ClassDetail {
        iri: t.iri(c).to_string(),
        name: t.name(c).to_string(),
        label: t.label(c).map(str::to_string),
        depth: t.depth(c),
        parents: dtos(t.parents(c)),
        children: dtos(t.children(c)),
        ancestors: ancestors
            .iter()
            .map(|&(_, a)| ClassDto::new(t, a))
            .collect(),
    }))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SimilarityQuery {
    /// A class (IRI or unique local name).
    #[param(value_type = super::contract::ClassRefSchema)]
    pub a: String,
    /// Another class.
    #[param(value_type = super::contract::ClassRefSchema)]
    pub b: String,
}

/// Wu-Palmer similarity with what it was computed from.
#[derive(Debug, Serialize, ToSchema)]
pub struct SimilarityDto {
    pub a: ClassDto,
    pub b: ClassDto,
    /// 2·depth(LCS) / (depth(a) + depth(b)) on a tree; 1 for a class with itself.
    pub similarity: f64,
    /// Least common subsumer: the deepest common ancestor.
    pub lcs: ClassDto,
    pub depth_a: u32,
    pub depth_b: u32,
    pub depth_lcs: u32,
}

/// Wu-Palmer similarity of two classes.
#[utoipa::path(
    get,
    path = "/v1/similarity",
    tag = "classes",
    params(SimilarityQuery),
    responses((status = 200, body = SimilarityDto), (status = 404, body = super::Problem))
)]
#[tracing::instrument(skip(state))]
async fn similarity(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<SimilarityQuery>,
) -> Result<ApiJson<SimilarityDto>, ApiError> {
    let catalog = state.knowledge.snapshot();
    let t = catalog.taxonomy();
    let a = resolve(&catalog, "a", &q.a)?;
    let b = resolve(&catalog, "b", &q.b)?;
    let s = t.similarity_detail(a, b);
    Ok(ApiJson(SimilarityDto {
        a: ClassDto::new(t, a),
        b: ClassDto::new(t, b),
        similarity: s.similarity,
        lcs: ClassDto::new(t, s.lcs),
        depth_a: s.depth_a,
        depth_b: s.depth_b,
        depth_lcs: s.depth_lcs,
    }))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ClusterQuery {
    /// The action whose models count.
    #[param(value_type = super::contract::NameSchema)]
    pub action: String,
    /// Qualitative mode (default `default`).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
}

/// One member of C_o.
#[derive(Debug, Serialize, ToSchema)]
pub struct ClusterCandidate {
    #[serde(flatten)]
    pub core: CandidateCore,
}

/// The object cluster C_o for an action and mode.
#[derive(Debug, Serialize, ToSchema)]
pub struct ClusterDto {
    pub object_class: ClassDto,
    pub action: String,
    pub mode: String,
    pub candidates: Vec<ClusterCandidate>,
}

/// The object cluster C_o: ancestors, siblings and children of the class
/// that have an active model for the action and mode.
#[utoipa::path(
    get,
    path = "/v1/clusters/{class}",
    tag = "classes",
    params(("class" = super::contract::ClassRefSchema, Path, description = "IRI (percent-encoded) or unique local name"), ClusterQuery),
    responses((status = 200, body = ClusterDto), (status = 404, description = "Unknown class, or unknown action (not in use: no stored hyperparameters, no active model; `suggestions` lists close names)", body = super::Problem))
)]
#[tracing::instrument(skip(state))]
async fn cluster(
    State(state): State<SharedState>,
    ApiPath(class): ApiPath<String>,
    ApiQuery(q): ApiQuery<ClusterQuery>,
) -> Result<ApiJson<ClusterDto>, ApiError> {
    let action = Name::parse("action", &q.action)?;
    let mode = Name::mode(q.mode.as_deref())?;
    let view = state
        .service
        .cluster(
            &class,
            action.as_str().to_string(),
            mode.as_str().to_string(),
        )
        .await?;
    let t = view.catalog.taxonomy();
    let candidates = view
        .candidates
        .iter()
        .map(|a| ClusterCandidate {
            core: CandidateCore::new(t, a),
        })
        .collect();
    Ok(ApiJson(ClusterDto {
        object_class: ClassDto::new(t, view.object),
        action: action.as_str().to_string(),
        mode: mode.as_str().to_string(),
        candidates,
    }))
}

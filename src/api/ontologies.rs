use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{HeaderMap, StatusCode, header};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::extract::Page;
use super::{ApiError, ApiJson, ApiPath, ApiQuery, SharedState};
use crate::ontology::Format;
use crate::store::OntologyRecord;

pub fn router(upload_limit: usize) -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(upload_ontology, list_ontologies))
        .layer(DefaultBodyLimit::max(upload_limit))
        .routes(routes!(active_ontology))
        .routes(routes!(activate_ontology))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct UploadQuery {
    /// `true`: parse and compare only; answer what the upload would change
    /// (200, [`UploadPreviewDto`]) and store nothing.
    pub dry_run: Option<bool>,
}

/// What an upload would change (`dry_run=true`); nothing is stored.
#[derive(Debug, Serialize, ToSchema)]
pub struct UploadPreviewDto {
    /// Always true: nothing was stored.
    pub dry_run: bool,
    pub format: String,
    pub classes: i64,
    pub subclass_edges: i64,
    pub max_depth: i64,
    pub multi_parent_classes: i64,
    pub sha256: String,
    /// The parser's warnings, as they would be stored.
    pub warnings: Vec<String>,
    /// Classes the new version has and the active one lacks.
    pub classes_added: usize,
    /// The first 20 of them, by IRI.
    pub classes_added_sample: Vec<String>,
    /// Classes the active version has and the new one lacks.
    pub classes_removed: usize,
    /// The first 20 of them, by IRI.
    pub classes_removed_sample: Vec<String>,
    /// Ids of active models whose class the new version lacks: they would
    /// be kept but could not be selected.
    pub orphaned_models: Vec<i64>,
    /// Pair-count rows (one per action, mode, object class, model class)
    /// whose object or model class the new version lacks: kept, unused.
    pub orphaned_pairs: u64,
    /// The outcomes those pairs hold.
    pub orphaned_outcomes: u64,
    /// P_t rows whose object class the new version lacks.
    pub orphaned_states: u64,
}

/// An upload: stored (201) or previewed (200).
#[derive(Debug, Serialize, ToSchema)]
#[serde(untagged)]
pub enum UploadAnswer {
    Stored(OntologyDto),
    Preview(UploadPreviewDto),
}

/// A stored ontology version.
#[derive(Debug, Serialize, ToSchema)]
pub struct OntologyDto {
    pub id: i64,
    pub format: String,
    /// Classes, owl:Thing included.
    pub classes: i64,
    pub subclass_edges: i64,
    pub max_depth: i64,
    pub multi_parent_classes: i64,
    pub sha256: String,
    pub warnings: Vec<String>,
    pub active: bool,
    pub created_at: String,
}

impl From<&OntologyRecord> for OntologyDto {
    fn from(r: &OntologyRecord) -> Self {
        OntologyDto {
            id: r.id,
            format: r.format.clone(),
            classes: r.classes,
            subclass_edges: r.subclass_edges,
            max_depth: r.max_depth,
            multi_parent_classes: r.multi_parent_classes,
            sha256: r.sha256.clone(),
            warnings: r.warnings.clone(),
            active: r.active,
            created_at: r.created_at.clone(),
        }
    }
}

/// Upload a new ontology version and make it active.
///
/// The body is RDF/XML (`application/rdf+xml`) or Turtle (`text/turtle`).
/// Experience is keyed by class IRI, so every outcome is kept. With
/// `dry_run=true` the document is parsed and compared with the active
/// version, the answer (200) says which classes it adds and removes and
/// which models and experience it would orphan, and nothing is stored.
#[utoipa::path(
    post,
    path = "/v1/ontologies",
    tag = "ontologies",
    params(UploadQuery),
    request_body(description = "The ontology document", content((String = "application/rdf+xml"), (String = "text/turtle"))),
    responses(
        (status = 201, description = "Stored and active", body = OntologyDto),
        (status = 200, description = "Dry run: what the upload would change; nothing stored", body = UploadPreviewDto),
        (status = 413, description = "Too large", body = super::Problem),
        (status = 415, description = "Not RDF/XML or Turtle", body = super::Problem),
        (status = 422, description = "Malformed, cyclic, hostile or empty ontology", body = super::Problem),
    )
)]
#[tracing::instrument(skip_all, fields(bytes = body.len()))]
async fn upload_ontology(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<UploadQuery>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<(StatusCode, ApiJson<UploadAnswer>), ApiError> {
    let media = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .ok_or_else(|| {
            ApiError::UnsupportedMediaType(
                "set Content-Type to application/rdf+xml or text/turtle".into(),
            )
        })?;
    let format = Format::from_media_type(media)?;
    if q.dry_run.unwrap_or(false) {
        let p = state
            .service
            .preview_ontology(body.to_vec(), format, &state.ontology_limits)
            .await?;
        let dto = UploadPreviewDto {
            dry_run: true,
            format: crate::service::ontology::format_slug(format).to_string(),
            classes: p.classes,
            subclass_edges: p.subclass_edges,
            max_depth: p.max_depth,
            multi_parent_classes: p.multi_parent_classes,
            sha256: p.sha256,
            warnings: p.warnings,
            classes_added: p.classes_added,
            classes_added_sample: p.added_sample,
            classes_removed: p.classes_removed,
            classes_removed_sample: p.removed_sample,
            orphaned_models: p.orphaned_models,
            orphaned_pairs: p.orphaned_pairs,
            orphaned_outcomes: p.orphaned_outcomes,
            orphaned_states: p.orphaned_states,
        };
        return Ok((StatusCode::OK, ApiJson(UploadAnswer::Preview(dto))));
    }
    let record = state
        .service
        .upload_ontology(body.to_vec(), format, &state.ontology_limits)
        .await?;
    Ok((
        StatusCode::CREATED,
        ApiJson(UploadAnswer::Stored(OntologyDto::from(&record))),
    ))
}

/// Make an earlier stored version the active one again.
///
/// A catalog change like an upload: the version's stored source is parsed
/// again and becomes the taxonomy of every later request; experience is
/// keyed by class IRI and is kept across the switch.
#[utoipa::path(
    post,
    path = "/v1/ontologies/{id}/activate",
    tag = "ontologies",
    params(("id" = i64, Path, description = "Ontology version id")),
    responses(
        (status = 200, description = "Active now", body = OntologyDto),
        (status = 404, description = "No such version", body = super::Problem),
        (status = 422, description = "The stored version no longer loads", body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn activate_ontology(
    State(state): State<SharedState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<ApiJson<OntologyDto>, ApiError> {
    let record = state
        .service
        .activate_ontology(id, &state.ontology_limits)
        .await?;
    Ok(ApiJson(OntologyDto::from(&record)))
}

/// Every stored ontology version, newest first, in the `{items, next_cursor}`
/// envelope of every list. Versions are few (one per upload) and carry no
/// source, so they come in one page: `next_cursor` is always null.
#[utoipa::path(
    get,
    path = "/v1/ontologies",
    tag = "ontologies",
    responses((status = 200, body = Page<OntologyDto>))
)]
#[tracing::instrument(skip_all)]
async fn list_ontologies(
    State(state): State<SharedState>,
) -> Result<ApiJson<Page<OntologyDto>>, ApiError> {
    let list = state.service.ontologies().await?;
    Ok(ApiJson(Page {
        items: list.iter().map(OntologyDto::from).collect(),
        next_cursor: None,
    }))
}

/// The active ontology version.
#[utoipa::path(
    get,
    path = "/v1/ontologies/active",
    tag = "ontologies",
    responses((status = 200, body = OntologyDto))
)]
#[tracing::instrument(skip_all)]
async fn active_ontology(State(state): State<SharedState>) -> ApiJson<OntologyDto> {
    let catalog = state.service.catalog();
    let mut dto = OntologyDto::from(&catalog.ontology.record);
    dto.active = true;
    ApiJson(dto)
}

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{HeaderMap, StatusCode, header};
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::{ApiError, ApiJson, SharedState};
use crate::ontology::Format;
use crate::store::OntologyRecord;

pub fn router(upload_limit: usize) -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(upload_ontology, list_ontologies))
        .layer(DefaultBodyLimit::max(upload_limit))
        .routes(routes!(active_ontology))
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
/// Experience is keyed by class IRI, so every outcome is kept.
#[utoipa::path(
    post,
    path = "/v1/ontologies",
    tag = "ontologies",
    request_body(description = "The ontology document", content((String = "application/rdf+xml"), (String = "text/turtle"))),
    responses(
        (status = 201, description = "Stored and active", body = OntologyDto),
        (status = 413, description = "Too large", body = super::Problem),
        (status = 415, description = "Not RDF/XML or Turtle", body = super::Problem),
        (status = 422, description = "Malformed, cyclic, hostile or empty ontology", body = super::Problem),
    )
)]
#[tracing::instrument(skip_all, fields(bytes = body.len()))]
async fn upload_ontology(
    State(state): State<SharedState>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<(StatusCode, ApiJson<OntologyDto>), ApiError> {
    let media = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .ok_or_else(|| {
            ApiError::UnsupportedMediaType(
                "set Content-Type to application/rdf+xml or text/turtle".into(),
            )
        })?;
    let format = Format::from_media_type(media)?;
    let record = state
        .service
        .upload_ontology(body.to_vec(), format, &state.ontology_limits)
        .await?;
    Ok((StatusCode::CREATED, ApiJson(OntologyDto::from(&record))))
}

/// Every stored ontology version, newest first.
#[utoipa::path(
    get,
    path = "/v1/ontologies",
    tag = "ontologies",
    responses((status = 200, body = Vec<OntologyDto>))
)]
#[tracing::instrument(skip_all)]
async fn list_ontologies(
    State(state): State<SharedState>,
) -> Result<ApiJson<Vec<OntologyDto>>, ApiError> {
    let list = state.service.ontologies().await?;
    Ok(ApiJson(list.iter().map(OntologyDto::from).collect()))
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

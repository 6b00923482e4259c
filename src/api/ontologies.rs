use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{HeaderMap, StatusCode, header};
use serde::Serialize;
use sha2::{Digest, Sha256};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::{ApiError, ApiJson, SharedState};
use crate::catalog::{ActiveOntology, Catalog};
use crate::ontology::{self, Format};
use crate::service::catalog;
use crate::store::{self, NewOntology, OntologyRecord};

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

/// How a format is stored in `ontologies.format`.
fn format_slug(f: Format) -> &'static str {
    match f {
        Format::RdfXml => "rdfxml",
        Format::Turtle => "turtle",
    }
}

/// The format of a stored version (the column's CHECK allows only these two).
pub(crate) fn stored_format(slug: &str) -> Format {
    if slug == "turtle" {
        Format::Turtle
    } else {
        Format::RdfXml
    }
}

/// Stores a parsed document as the new active version.
pub(crate) async fn store_active(
    conn: &mut sqlx::SqliteConnection,
    bytes: &[u8],
    format: Format,
    taxonomy: &crate::ontology::Taxonomy,
    warnings: &[String],
) -> Result<OntologyRecord, store::StoreError> {
    let stats = taxonomy.stats();
    let sha256 = hex::encode(Sha256::digest(bytes));
    store::insert_active_ontology(
        conn,
        &NewOntology {
            sha256: &sha256,
            format: format_slug(format),
            source: bytes,
            classes: stats.classes as i64,
            subclass_edges: stats.subclass_edges as i64,
            max_depth: i64::from(stats.max_depth),
            multi_parent_classes: stats.multi_parent_classes as i64,
            warnings,
        },
    )
    .await
}

/// Parses, checks and stores an ontology, and makes it the active one.
///
/// Returns the stored record with the upload's warnings, which also name
/// active models whose class the new version does not contain.
pub async fn install(
    state: &SharedState,
    bytes: &[u8],
    format: Format,
) -> Result<OntologyRecord, ApiError> {
    let limits = state.ontology_limits.clone();
    let owned = bytes.to_vec();
    // Parsing a large ontology takes CPU time; keep it off the async workers.
    let loaded = tokio::task::spawn_blocking(move || ontology::load(&owned, format, &limits))
        .await
        .map_err(|e| ApiError::Internal(format!("ontology parser task failed: {e}")))??;
    let taxonomy = loaded.taxonomy;

    let record = catalog::change(
        &state.store,
        &state.knowledge,
        async |tx, _current| -> Result<_, ApiError> {
    let models = store::active_models(tx).await?;
    let mut warnings = loaded.warnings;
    for m in &models {
        let known = taxonomy
            .lookup(&m.object_class)
            .is_ok_and(|c| taxonomy.iri(c) == m.object_class);
        if !known {
            warnings.push(format!(
                "model {} ('{}', action '{}', mode '{}') is for class {}, which this ontology does not contain; it is kept but cannot be selected",
                m.id, m.name, m.action, m.mode, m.object_class
            ));
        }
    }
    let record = store_active(tx, bytes, format, &taxonomy, &warnings).await?;
    let actions = store::list_actions(tx).await?;
    let catalog = Catalog::new(
        Arc::new(ActiveOntology {
            record: record.clone(),
            taxonomy,
        }),
        models,
        actions,
    );
    Ok((record, catalog))
        },
    )
    .await?;
    tracing::info!(
        id = record.id,
        classes = record.classes,
        sha256 = %record.sha256,
        "ontology installed"
    );
    Ok(record)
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
    let record = install(&state, &body, format).await?;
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
    let mut conn = state.store.read().await?;
    let list = store::list_ontologies(&mut conn).await?;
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
    let catalog = state.knowledge.snapshot();
    let mut dto = OntologyDto::from(&catalog.ontology.record);
    dto.active = true;
    ApiJson(dto)
}

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{HeaderMap, StatusCode, header};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use std::collections::BTreeMap;

use super::extract::{KeyListParams, Page};
use super::{ApiError, ApiJson, ApiPath, ApiQuery, SharedState};
use crate::ontology::Format;
use crate::service::irimap::{Carried, IriMapRequest, MAX_IRI_MAP};
use crate::service::ontology::{OrphanPolicy, Orphans, format_slug};
use crate::store::{IriMapping, OntologyRecord};

pub fn router(upload_limit: usize) -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(upload_ontology, list_ontologies))
        .layer(DefaultBodyLimit::max(upload_limit))
        .routes(routes!(active_ontology))
        .routes(routes!(activate_ontology))
        .routes(routes!(ontology_iri_map))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct UploadQuery {
    /// `true`: parse and compare only; answer what the upload would change
    /// (200, [`UploadPreviewDto`]) and store nothing.
    pub dry_run: Option<bool>,
    /// `true`: carry experience from each IRI of the active version that
    /// the new one lacks to the class the document declares
    /// `owl:equivalentClass` to it. A JSON body may give it as its own
    /// field instead (both given must agree).
    pub equivalent_classes: Option<bool>,
    /// `allow`: store the version even though it would orphan active models
    /// or experience (classes it lacks that have models, pair counts or
    /// P_t; they are kept, unused). Without it such an upload is a 409 that
    /// says what it would orphan. An IRI mapping that carries everything
    /// needs no confirmation.
    #[param(inline)]
    pub orphan: Option<OrphanParam>,
}

/// Whether a catalog change may orphan models and experience.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum OrphanParam {
    /// Go ahead: what is orphaned is kept and counts again under a version
    /// with those classes.
    Allow,
    /// Refuse with 409 (the default).
    Refuse,
}

impl OrphanParam {
    fn policy(p: Option<OrphanParam>) -> OrphanPolicy {
        match p {
            Some(OrphanParam::Allow) => OrphanPolicy::Allow,
            Some(OrphanParam::Refuse) | None => OrphanPolicy::Refuse,
        }
    }
}

/// The query of an activation.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ActivateQuery {
    /// `allow`: activate even though the version would orphan active models
    /// or experience; without it that is a 409 saying what it would orphan.
    #[param(inline)]
    pub orphan: Option<OrphanParam>,
}

/// An active model a change would orphan.
#[derive(Debug, Serialize, ToSchema)]
pub struct OrphanedModelDto {
    pub id: i64,
    pub action: String,
    pub mode: String,
    /// The IRI of its class, which the version lacks.
    pub object_class: String,
}

/// What an ontology version would orphan once active: the same document in
/// a dry run and in the 409 that refuses an unconfirmed upload.
#[derive(Debug, Serialize, ToSchema)]
pub struct OrphansDto {
    /// Active models whose class the version lacks.
    pub models: usize,
    /// The first 20 of them, by id.
    pub model_examples: Vec<OrphanedModelDto>,
    /// Pair-count rows whose object or model class the version lacks, and
    /// the outcomes they count.
    pub pairs: u64,
    pub outcomes: u64,
    /// P_t rows holding at least one update whose object class it lacks.
    pub states: u64,
    /// The first 20 class IRIs (byte order) named by what would be orphaned.
    pub class_examples: Vec<String>,
}

impl From<&Orphans> for OrphansDto {
    fn from(o: &Orphans) -> Self {
        OrphansDto {
            models: o.models.len(),
            model_examples: o
                .model_examples
                .iter()
                .map(|m| OrphanedModelDto {
                    id: m.id,
                    action: m.action.clone(),
                    mode: m.mode.clone(),
                    object_class: m.object_class.clone(),
                })
                .collect(),
            pairs: o.pairs,
            outcomes: o.outcomes,
            states: o.states,
            class_examples: o.class_examples.clone(),
        }
    }
}

/// The syntax of a document sent inside a JSON upload.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum DocumentFormat {
    Rdfxml,
    Turtle,
}

/// An upload as JSON (`Content-Type: application/json`): the document with
/// an IRI mapping that carries experience across a change of class IRIs.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct JsonUpload {
    pub format: DocumentFormat,
    /// The ontology document's text.
    pub document: String,
    /// Old class IRI -> new class IRI, at most 100,000 entries. Each new
    /// IRI must be a class of this document; each old one a class of the
    /// active version (or an IRI stored experience uses) that this document
    /// lacks. An entry wins over an `owl:equivalentClass` pair for the same
    /// old IRI.
    #[serde(default, deserialize_with = "unique_entries")]
    #[schema(value_type = Option<BTreeMap<String, String>>)]
    pub iri_map: Option<BTreeMap<String, String>>,
    /// Also map by the document's `owl:equivalentClass` axioms between
    /// named classes (as the query parameter does for a raw body).
    #[serde(default)]
    pub equivalent_classes: Option<bool>,
}

/// `iri_map` as a map that names each old IRI once: JSON allows a repeated
/// key, and silently keeping the last of two targets would carry experience
/// somewhere the client may not have meant.
fn unique_entries<'de, D>(d: D) -> Result<Option<BTreeMap<String, String>>, D::Error>
where
    D: serde::Deserializer<'de>,
{
    struct Entries;
    impl<'de> serde::de::Visitor<'de> for Entries {
        type Value = Option<BTreeMap<String, String>>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an object from old class IRI to new class IRI")
        }
        fn visit_unit<E: serde::de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(
            self,
            mut m: A,
        ) -> Result<Self::Value, A::Error> {
            let mut out = BTreeMap::new();
            while let Some((old, new)) = m.next_entry::<String, String>()? {
                if out.contains_key(&old) {
                    return Err(serde::de::Error::custom(format!(
                        "iri_map names {} twice",
                        crate::ontology::excerpt(&old)
                    )));
                }
                out.insert(old, new);
            }
            Ok(Some(out))
        }
    }
    d.deserialize_any(Entries)
}

/// One applied mapping entry.
#[derive(Debug, Serialize, ToSchema)]
pub struct IriMappingDto {
    pub old_iri: String,
    pub new_iri: String,
    /// `map` (the upload's `iri_map`) or `equivalent_class` (the document).
    pub origin: String,
}

impl From<&IriMapping> for IriMappingDto {
    fn from(m: &IriMapping) -> Self {
        IriMappingDto {
            old_iri: m.old_iri.clone(),
            new_iri: m.new_iri.clone(),
            origin: m.origin.as_str().to_string(),
        }
    }
}

/// What an IRI mapping carried over (or, in a dry run, would carry).
#[derive(Debug, Serialize, ToSchema)]
pub struct CarriedDto {
    /// Mapping entries applied, and how many of them came from
    /// `owl:equivalentClass`.
    pub entries: usize,
    pub from_equivalent_classes: usize,
    /// The first 20 entries by old IRI; every entry is listed by
    /// `GET /v1/ontologies/{id}/iri-map`.
    pub sample: Vec<IriMappingDto>,
    /// Active models whose object class was rewritten to the new IRI.
    pub models_remapped: Vec<i64>,
    /// Pair-count rows moved to the new IRIs, and the outcomes they count.
    pub pairs_carried: u64,
    pub outcomes_carried: u64,
    /// Rows under a new IRI that got more than one old row (or an old row
    /// and counts already stored there): successes and failures summed.
    pub pairs_merged: u64,
    /// P_t rows moved to the new object IRI, keeping t.
    pub states_carried: u64,
    /// P_t rows dropped because several met on one new object (it restarts
    /// from the prior; its summed pair counts keep the evidence).
    pub states_dropped: u64,
    /// P_t rows of other objects whose candidate IRIs were renamed.
    pub states_rekeyed: u64,
}

impl From<&Carried> for CarriedDto {
    fn from(c: &Carried) -> Self {
        CarriedDto {
            entries: c.entries,
            from_equivalent_classes: c.from_equivalent_classes,
            sample: c.sample.iter().map(IriMappingDto::from).collect(),
            models_remapped: c.models.clone(),
            pairs_carried: c.pairs.rows,
            outcomes_carried: c.pairs.outcomes,
            pairs_merged: c.pairs.merged,
            states_carried: c.states_carried,
            states_dropped: c.states_dropped,
            states_rekeyed: c.states_rekeyed,
        }
    }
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
    /// P_t rows (holding at least one update) whose object class the new
    /// version lacks.
    pub orphaned_states: u64,
    /// The same orphans, with examples, as the 409 of an unconfirmed upload
    /// would report them.
    pub orphans: OrphansDto,
    /// True when the upload would orphan something: without `orphan=allow`
    /// it would be refused with 409.
    pub needs_confirmation: bool,
    /// With an IRI mapping: what it would carry over; the orphan counts are
    /// then those the mapping leaves.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iri_map: Option<CarriedDto>,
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
    /// How many IRI mapping entries the upload of this version applied
    /// (listed by `GET /v1/ontologies/{id}/iri-map`).
    pub iri_mappings: u64,
    /// In the answer to an upload with an IRI mapping: what it carried over.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iri_map_applied: Option<CarriedDto>,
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
            iri_mappings: 0,
            iri_map_applied: None,
        }
    }
}

/// Upload a new ontology version and make it active.
///
/// The body is RDF/XML (`application/rdf+xml`) or Turtle (`text/turtle`),
/// or JSON (`application/json`, the `JsonUpload` schema) holding the document with
/// an IRI mapping. Experience is keyed by class IRI, so every outcome is
/// kept; a mapping (`iri_map`, `equivalent_classes`) also carries models,
/// pair counts and P_t from IRIs the new version lacks to their new IRIs in
/// the same transaction (history keeps its IRIs). With `dry_run=true` the
/// document is parsed and compared with the active version, the answer
/// (200) says which classes it adds and removes, which models and
/// experience it would orphan and what a mapping would carry over, and
/// nothing is stored. An upload that would orphan active models or
/// experience (classes the new version lacks that have models, pair counts
/// or P_t, after the mapping if there is one) is refused with 409 and an
/// `orphans` report unless `orphan=allow` confirms it.
#[utoipa::path(
    post,
    path = "/v1/ontologies",
    tag = "ontologies",
    params(UploadQuery),
    request_body(description = "The ontology document, or JSON with the document and an IRI mapping", content((String = "application/rdf+xml"), (String = "text/turtle"), (JsonUpload = "application/json"))),
    responses(
        (status = 201, description = "Stored and active", body = OntologyDto),
        (status = 200, description = "Dry run: what the upload would change; nothing stored", body = UploadPreviewDto),
        (status = 409, description = "The upload would orphan active models or experience and `orphan=allow` was not given (the problem's `orphans` says what, with counts and examples), or the IRI mapping would give two active models one (action, mode, class); nothing stored", body = super::Problem),
        (status = 413, description = "Too large", body = super::Problem),
        (status = 415, description = "Not RDF/XML, Turtle or JSON", body = super::Problem),
        (status = 422, description = "Malformed, cyclic, hostile or empty ontology, or an invalid IRI mapping (the offending IRI named); nothing stored", body = super::Problem),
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
                "set Content-Type to application/rdf+xml, text/turtle or application/json".into(),
            )
        })?;
    let (document, format, request) = if is_json(media) {
        let upload: JsonUpload = serde_json::from_slice(&body).map_err(|e| {
            if e.is_syntax() || e.is_eof() {
                ApiError::bad_request(format!("malformed JSON: {e}"))
            } else {
                ApiError::unprocessable(format!("invalid request body: {e}"))
            }
        })?;
        let explicit = upload.iri_map.unwrap_or_default();
        if explicit.len() > MAX_IRI_MAP {
            return Err(ApiError::unprocessable(format!(
                "iri_map has {} entries; at most {MAX_IRI_MAP} are allowed",
                explicit.len()
            )));
        }
        let format = match upload.format {
            DocumentFormat::Rdfxml => Format::RdfXml,
            DocumentFormat::Turtle => Format::Turtle,
        };
        // The switch may come in the body or the query; given in both, the
        // two must agree.
        let equivalent_classes = match (upload.equivalent_classes, q.equivalent_classes) {
            (Some(body), Some(query)) if body != query => {
                return Err(ApiError::unprocessable(format!(
                    "equivalent_classes is {body} in the body and {query} in the query"
                )));
            }
            (body, query) => body.or(query).unwrap_or(false),
        };
        let request = IriMapRequest {
            explicit,
            equivalent_classes,
        };
        (upload.document.into_bytes(), format, request)
    } else {
        let format = Format::from_media_type(media)?;
        let request = IriMapRequest {
            explicit: BTreeMap::new(),
            equivalent_classes: q.equivalent_classes.unwrap_or(false),
        };
        (body.to_vec(), format, request)
    };
    if q.dry_run.unwrap_or(false) {
        let p = state
            .service
            .preview_ontology(document, format, &request, &state.ontology_limits)
            .await?;
        let dto = UploadPreviewDto {
            dry_run: true,
            format: format_slug(format).to_string(),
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
            orphaned_models: p.orphans.models.clone(),
            orphaned_pairs: p.orphans.pairs,
            orphaned_outcomes: p.orphans.outcomes,
            orphaned_states: p.orphans.states,
            orphans: OrphansDto::from(&p.orphans),
            needs_confirmation: !p.orphans.is_empty(),
            iri_map: p.carried.as_ref().map(CarriedDto::from),
        };
        return Ok((StatusCode::OK, ApiJson(UploadAnswer::Preview(dto))));
    }
    let uploaded = state
        .service
        .upload_ontology(
            document,
            format,
            &request,
            &state.ontology_limits,
            OrphanParam::policy(q.orphan),
        )
        .await?;
    let mut dto = OntologyDto::from(&uploaded.record);
    if let Some(c) = &uploaded.carried {
        dto.iri_mappings = c.entries as u64;
        dto.iri_map_applied = Some(CarriedDto::from(c));
    }
    Ok((StatusCode::CREATED, ApiJson(UploadAnswer::Stored(dto))))
}

/// Whether a media type is JSON (parameters and case ignored).
fn is_json(media: &str) -> bool {
    media
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .eq_ignore_ascii_case("application/json")
}

/// The IRI mapping applied when a version was uploaded.
///
/// By old IRI in byte order, in pages; empty for a version uploaded
/// without one. Activating a version again applies nothing: experience
/// stays under the IRIs it was carried to.
#[utoipa::path(
    get,
    path = "/v1/ontologies/{id}/iri-map",
    tag = "ontologies",
    params(("id" = i64, Path, description = "Ontology version id"), KeyListParams),
    responses(
        (status = 200, body = Page<IriMappingDto>),
        (status = 404, description = "No such version", body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn ontology_iri_map(
    State(state): State<SharedState>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<KeyListParams>,
) -> Result<ApiJson<Page<IriMappingDto>>, ApiError> {
    let limit = q.limit()?;
    let after = q.after()?;
    let items = state
        .service
        .iri_mappings(id, after.as_deref(), limit)
        .await?;
    let full = items.len() as i64 == limit;
    let next = full
        .then(|| items.last().map(|m| m.old_iri.clone()))
        .flatten();
    Ok(ApiJson(Page::keyed(
        items.iter().map(IriMappingDto::from).collect(),
        next.as_deref(),
    )))
}

/// Make an earlier stored version the active one again.
///
/// A catalog change like an upload: the version's stored source is parsed
/// again and becomes the taxonomy of every later request; experience is
/// keyed by class IRI and is kept across the switch. Like an upload, a
/// version that would orphan active models or experience is refused (409
/// with `orphans`) unless `orphan=allow` confirms it.
#[utoipa::path(
    post,
    path = "/v1/ontologies/{id}/activate",
    tag = "ontologies",
    params(("id" = i64, Path, description = "Ontology version id"), ActivateQuery),
    responses(
        (status = 200, description = "Active now", body = OntologyDto),
        (status = 404, description = "No such version", body = super::Problem),
        (status = 409, description = "The version would orphan active models or experience and `orphan=allow` was not given (the problem's `orphans` says what); nothing changed", body = super::Problem),
        (status = 422, description = "The stored version no longer loads", body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn activate_ontology(
    State(state): State<SharedState>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<ActivateQuery>,
) -> Result<ApiJson<OntologyDto>, ApiError> {
    let record = state
        .service
        .activate_ontology(id, &state.ontology_limits, OrphanParam::policy(q.orphan))
        .await?;
    let mut dto = OntologyDto::from(&record);
    dto.iri_mappings = state.service.iri_mapping_count(record.id).await?;
    Ok(ApiJson(dto))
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
    let (list, counts) = state.service.ontologies_with_mappings().await?;
    Ok(ApiJson(Page {
        items: list
            .iter()
            .map(|r| {
                let mut dto = OntologyDto::from(r);
                dto.iri_mappings = counts.get(&r.id).copied().unwrap_or(0);
                dto
            })
            .collect(),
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
async fn active_ontology(
    State(state): State<SharedState>,
) -> Result<ApiJson<OntologyDto>, ApiError> {
    let catalog = state.service.catalog();
    let mut dto = OntologyDto::from(&catalog.ontology.record);
    dto.active = true;
    dto.iri_mappings = state
        .service
        .iri_mapping_count(catalog.ontology.record.id)
        .await?;
    Ok(ApiJson(dto))
}

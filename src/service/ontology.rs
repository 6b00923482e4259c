//! Uploading an ontology version: parse, check, store as the active one,
//! rebuild the catalog on it.

use std::sync::Arc;

use sha2::{Digest, Sha256};

use super::catalog::{ChangeTx, carried_map};
use super::irimap::{self, Carried, IriMap, IriMapRequest};
use super::views::EXPORT_PAGE;
use super::{Service, ServiceError};
use crate::catalog::{ActiveOntology, Catalog};
use crate::ontology::{self, Format, Taxonomy};
use crate::store::{ModelRecord, NewOntology, ObjectKey, OntologyRecord, PairFilter};

/// How a format is stored in `ontologies.format`.
pub fn format_slug(f: Format) -> &'static str {
    match f {
        Format::RdfXml => "rdfxml",
        Format::Turtle => "turtle",
    }
}

/// The format of a stored version (the column's CHECK allows only these two).
pub fn stored_format(slug: &str) -> Format {
    if slug == "turtle" {
        Format::Turtle
    } else {
        Format::RdfXml
    }
}

/// The row to store for a parsed document.
pub(crate) fn new_ontology(
    source: Vec<u8>,
    format: Format,
    taxonomy: &Taxonomy,
    warnings: Vec<String>,
) -> NewOntology {
    let stats = taxonomy.stats();
    NewOntology {
        sha256: hex::encode(Sha256::digest(&source)),
        format: format_slug(format).to_string(),
        source,
        classes: stats.classes as i64,
        subclass_edges: stats.subclass_edges as i64,
        max_depth: i64::from(stats.max_depth),
        multi_parent_classes: stats.multi_parent_classes as i64,
        warnings,
    }
}

/// How many examples each list of a dry run holds at most.
pub const DRY_RUN_SAMPLES: usize = 20;

/// What an upload would change, computed without storing anything.
#[derive(Debug, Clone, PartialEq)]
pub struct UploadPreview {
    /// The parsed document's statistics and warnings, as they would be stored.
    pub classes: i64,
    pub subclass_edges: i64,
    pub max_depth: i64,
    pub multi_parent_classes: i64,
    pub sha256: String,
    pub warnings: Vec<String>,
    /// Classes of the new version that the active one lacks: the count and
    /// the first [`DRY_RUN_SAMPLES`] IRIs in byte order.
    pub classes_added: usize,
    pub added_sample: Vec<String>,
    /// Classes of the active version that the new one lacks.
    pub classes_removed: usize,
    pub removed_sample: Vec<String>,
    /// What the new version would orphan, after the mapping if there is one:
    /// an upload is refused with it unless it is confirmed.
    pub orphans: Orphans,
    /// With an IRI mapping: what it would carry over. The orphans are then
    /// those left after the mapping.
    pub carried: Option<Carried>,
}

/// How many examples an orphan report lists at most.
pub const ORPHAN_EXAMPLES: usize = 20;

/// What an ontology version would leave without its class, once active:
/// active models and stored experience whose class IRI (after the upload's
/// mapping) it lacks. All of it would be kept, keyed by IRI, and count
/// again under a version with those classes; until then no selection uses
/// it, so a change that orphans anything must be confirmed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Orphans {
    /// Ids of the active models whose class the version lacks, ascending.
    pub models: Vec<i64>,
    /// The first [`ORPHAN_EXAMPLES`] of those models.
    pub model_examples: Vec<ModelRecord>,
    /// Pair-count rows whose object or model class the version lacks, and
    /// the outcomes they count.
    pub pairs: u64,
    pub outcomes: u64,
    /// P_t rows that hold at least one update (t > 0) for an object class
    /// the version lacks.
    pub states: u64,
    /// The first [`ORPHAN_EXAMPLES`] class IRIs, in byte order, that the
    /// orphaned models, pair counts and P_t rows name and the version lacks.
    pub class_examples: Vec<String>,
}

impl Orphans {
    /// Nothing would be orphaned.
    pub fn is_empty(&self) -> bool {
        self.models.is_empty() && self.pairs == 0 && self.states == 0
    }

    /// One sentence: what would be orphaned, for a person.
    pub fn summary(&self) -> String {
        let mut parts = Vec::new();
        if !self.models.is_empty() {
            parts.push(format!("{} active model(s)", self.models.len()));
        }
        if self.pairs > 0 {
            parts.push(format!(
                "{} pair-count row(s) holding {} outcome(s)",
                self.pairs, self.outcomes
            ));
        }
        if self.states > 0 {
            parts.push(format!("{} P_t row(s)", self.states));
        }
        let mut text = parts.join(", ");
        if !self.class_examples.is_empty() {
            let names: Vec<String> = self
                .class_examples
                .iter()
                .take(5)
                .map(|iri| ontology::excerpt(iri))
                .collect();
            text.push_str(&format!(" (classes such as {})", names.join(", ")));
        }
        text
    }

    fn example(&mut self, iri: &str) {
        if self.class_examples.len() >= ORPHAN_EXAMPLES
            && self
                .class_examples
                .last()
                .is_some_and(|l| l.as_str() <= iri)
        {
            return;
        }
        if let Err(at) = self
            .class_examples
            .binary_search_by(|e| e.as_str().cmp(iri))
        {
            self.class_examples.insert(at, iri.to_string());
            self.class_examples.truncate(ORPHAN_EXAMPLES);
        }
    }
}

/// Whether a catalog change may orphan models and experience.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OrphanPolicy {
    /// Refuse it (409) and store nothing: the default.
    #[default]
    Refuse,
    /// Go ahead (`?orphan=allow`): the orphans are kept, unused.
    Allow,
}

/// P_t rows read per page while looking for orphans.
const ORPHAN_STATES_PAGE: i64 = 1000;

/// What `taxonomy` would orphan of the models and experience the change
/// `tx` sees (after any mapping it applied). Reads pair counts and P_t page
/// by page, so a large store is never loaded at once.
async fn orphans(tx: &mut ChangeTx, taxonomy: &Taxonomy) -> Result<Orphans, ServiceError> {
    let has = |iri: &str| taxonomy.find(iri).is_some();
    let mut o = Orphans::default();
    for m in tx.active_models().await? {
        if !has(&m.object_class) {
            o.example(&m.object_class);
            o.models.push(m.id);
            if o.model_examples.len() < ORPHAN_EXAMPLES {
                o.model_examples.push(m);
            }
        }
    }
    let mut filter = PairFilter {
        limit: EXPORT_PAGE,
        ..PairFilter::default()
    };
    loop {
        let page = tx.pair_counts_page(&filter).await?;
        for p in &page {
            let (object, model) = (has(&p.key.object_class), has(&p.key.model_class));
            if object && model {
                continue;
            }
            o.pairs += 1;
            o.outcomes += p.counts.executions();
            if !object {
                o.example(&p.key.object_class);
            }
            if !model {
                o.example(&p.key.model_class);
            }
        }
        if page.len() < EXPORT_PAGE as usize {
            break;
        }
        filter.after = page.last().map(|p| p.key.clone());
    }
    let mut after: Option<ObjectKey> = None;
    loop {
        let page = tx.states_page(after.as_ref(), ORPHAN_STATES_PAGE).await?;
        for (key, state) in &page {
            // A row that never took an update holds nothing (PostgreSQL
            // creates one at t = 0 for every selection it locks).
            if state.t > 0 && !has(&key.object_class) {
                o.states += 1;
                o.example(&key.object_class);
            }
        }
        if page.len() < ORPHAN_STATES_PAGE as usize {
            break;
        }
        after = page.into_iter().last().map(|(k, _)| k);
    }
    Ok(o)
}

/// Refuses a change that would orphan something, unless allowed.
fn check_orphans(o: Orphans, policy: OrphanPolicy) -> Result<(), ServiceError> {
    if o.is_empty() || policy == OrphanPolicy::Allow {
        return Ok(());
    }
    Err(ServiceError::Orphans(Box::new(o)))
}

/// A stored upload.
#[derive(Debug, Clone, PartialEq)]
pub struct Uploaded {
    pub record: OntologyRecord,
    /// With an IRI mapping: what it carried over.
    pub carried: Option<Carried>,
}

/// Everything an upload does inside its catalog change, shared by the
/// upload and its dry run (which rolls it back): check the mapping, store
/// the version, carry the experience over. Returns the record, what was
/// carried and the active models afterwards.
#[allow(clippy::too_many_arguments)]
async fn install(
    tx: &mut ChangeTx,
    current: &Catalog,
    taxonomy: &Taxonomy,
    equivalents: &[(String, String)],
    request: &IriMapRequest,
    bytes: Vec<u8>,
    format: Format,
    mut warnings: Vec<String>,
) -> Result<(OntologyRecord, Carried, IriMap, Vec<ModelRecord>), ServiceError> {
    let (map, unknown) = irimap::resolve(request, equivalents, taxonomy, current.taxonomy())?;
    if !unknown.is_empty() {
        let missing = tx.without_experience(&unknown).await?;
        if let Some(first) = missing.first() {
            return Err(ServiceError::Invalid(format!(
                "iri_map maps {}, which is neither a class of the active ontology nor \
                 in stored experience (models, pair counts, P_t)",
                ontology::excerpt(first)
            )));
        }
    }
    let models = tx.active_models().await?;
    irimap::check_models(&models, &map)?;
    for m in &models {
        let class = map.apply(&m.object_class);
        if taxonomy.find(class).is_none() {
            warnings.push(format!(
                "model {} ('{}', action '{}', mode '{}') is for class {}, which this ontology does not contain; it is kept but cannot be selected",
                m.id, m.name, m.action, m.mode, class
            ));
        }
    }
    let new = new_ontology(bytes, format, taxonomy, warnings);
    let record = tx.insert_active_ontology(&new).await?;
    let carried = irimap::apply(tx, record.id, &map).await?;
    let models = if carried.models.is_empty() {
        models
    } else {
        tx.active_models().await?
    };
    Ok((record, carried, map, models))
}

impl Service {
    /// What [`Service::upload_ontology`] would change, storing nothing: the
    /// classes added and removed against the active version, and the
    /// models and experience whose classes the new version lacks.
    pub async fn preview_ontology(
        &self,
        bytes: Vec<u8>,
        format: Format,
        request: &IriMapRequest,
        limits: &ontology::Limits,
    ) -> Result<UploadPreview, ServiceError> {
        let limits = limits.clone();
        let (loaded, bytes) = tokio::task::spawn_blocking(move || {
            let loaded = ontology::load(&bytes, format, &limits);
            (loaded, bytes)
        })
        .await
        .map_err(|e| ServiceError::Internal(format!("ontology parser task failed: {e}")))?;
        let loaded = loaded?;
        let new = loaded.taxonomy;
        // The very statements of the upload, rolled back: the mapping (if
        // any) is applied and the orphans are counted on what it leaves, as
        // the upload counts them before it decides to go on.
        let (carried, orphans) = self
            .rehearse(async |tx, current| -> Result<_, ServiceError> {
                let carried = if request.is_empty() {
                    None
                } else {
                    let (_, carried, _, _) = install(
                        tx,
                        &current,
                        &new,
                        &loaded.equivalent_classes,
                        request,
                        bytes.clone(),
                        format,
                        Vec::new(),
                    )
                    .await?;
                    Some(carried)
                };
                Ok((carried, orphans(tx, &new).await?))
            })
            .await?;
        let catalog = self.knowledge.snapshot();
        let old = catalog.taxonomy();
        let has = |t: &Taxonomy, iri: &str| t.find(iri).is_some();
        let mut added: Vec<&str> = new
            .classes()
            .map(|c| new.iri(c))
            .filter(|iri| !has(old, iri))
            .collect();
        added.sort_unstable();
        let mut removed: Vec<&str> = old
            .classes()
            .map(|c| old.iri(c))
            .filter(|iri| !has(&new, iri))
            .collect();
        removed.sort_unstable();
        let stored = new_ontology(bytes, format, &new, loaded.warnings);
        Ok(UploadPreview {
            classes: stored.classes,
            subclass_edges: stored.subclass_edges,
            max_depth: stored.max_depth,
            multi_parent_classes: stored.multi_parent_classes,
            sha256: stored.sha256,
            warnings: stored.warnings,
            classes_added: added.len(),
            added_sample: added
                .iter()
                .take(DRY_RUN_SAMPLES)
                .map(|s| s.to_string())
                .collect(),
            classes_removed: removed.len(),
            removed_sample: removed
                .iter()
                .take(DRY_RUN_SAMPLES)
                .map(|s| s.to_string())
                .collect(),
            orphans,
            carried,
        })
    }

    /// Makes the stored version `id` the active one again, through the one
    /// catalog change: its stored source is parsed again (with today's
    /// limits) inside the change, so a version that no longer loads is
    /// refused and nothing changes.
    ///
    /// A version that would orphan active models or experience is refused
    /// ([`ServiceError::Orphans`]) unless `orphan` allows it.
    pub async fn activate_ontology(
        &self,
        id: i64,
        limits: &ontology::Limits,
        orphan: OrphanPolicy,
    ) -> Result<OntologyRecord, ServiceError> {
        let limits = limits.clone();
        let record = self
            .change(async |tx, _current| -> Result<_, ServiceError> {
                let stored = tx
                    .activate_ontology(id)
                    .await?
                    .ok_or_else(|| ServiceError::NotFound(format!("no ontology version {id}")))?;
                let format = stored_format(&stored.record.format);
                let source = stored.source;
                let loaded =
                    tokio::task::spawn_blocking(move || ontology::load(&source, format, &limits))
                        .await
                        .map_err(|e| {
                            ServiceError::Internal(format!("ontology parser task failed: {e}"))
                        })??;
                check_orphans(orphans(tx, &loaded.taxonomy).await?, orphan)?;
                let models = tx.active_models().await?;
                let actions = tx.actions().await?;
                let registered = tx.model_lineages().await?;
                let record = stored.record;
                // The version's own mapping, for outcomes of selections made
                // before its upload; activating applies nothing.
                let carried = carried_map(tx.iri_map_of(record.id).await?);
                let catalog = Catalog::new(
                    Arc::new(ActiveOntology {
                        record: record.clone(),
                        taxonomy: loaded.taxonomy,
                        carried,
                    }),
                    models,
                    actions,
                    registered,
                );
                Ok((record, catalog))
            })
            .await?;
        tracing::info!(id = record.id, sha256 = %record.sha256, "ontology version activated");
        Ok(record)
    }

    /// Parses, checks and stores an ontology, and makes it the active one;
    /// with a mapping, carries experience from the IRIs it maps in the same
    /// catalog change.
    ///
    /// Returns the stored record with the upload's warnings, which also name
    /// active models whose class the new version does not contain. An
    /// upload that would orphan active models or experience (what its
    /// mapping, if any, leaves) is refused with [`ServiceError::Orphans`]
    /// and nothing is stored, unless `orphan` allows it.
    pub async fn upload_ontology(
        &self,
        bytes: Vec<u8>,
        format: Format,
        request: &IriMapRequest,
        limits: &ontology::Limits,
        orphan: OrphanPolicy,
    ) -> Result<Uploaded, ServiceError> {
        let limits = limits.clone();
        // Parsing a large ontology takes CPU time; keep it off the async
        // workers. The bytes come back to be stored.
        let (loaded, bytes) = tokio::task::spawn_blocking(move || {
            let loaded = ontology::load(&bytes, format, &limits);
            (loaded, bytes)
        })
        .await
        .map_err(|e| ServiceError::Internal(format!("ontology parser task failed: {e}")))?;
        let loaded = loaded?;
        let taxonomy = loaded.taxonomy;
        let warnings = loaded.warnings;
        let equivalents = loaded.equivalent_classes;

        let (record, carried) = self
            .change(async |tx, current| -> Result<_, ServiceError> {
                let (record, carried, map, models) = install(
                    tx,
                    &current,
                    &taxonomy,
                    &equivalents,
                    request,
                    bytes,
                    format,
                    warnings,
                )
                .await?;
                check_orphans(orphans(tx, &taxonomy).await?, orphan)?;
                let actions = tx.actions().await?;
                let registered = tx.model_lineages().await?;
                let catalog = Catalog::new(
                    Arc::new(ActiveOntology {
                        record: record.clone(),
                        taxonomy,
                        carried: carried_map(map.entries().to_vec()),
                    }),
                    models,
                    actions,
                    registered,
                );
                Ok(((record, carried), catalog))
            })
            .await?;
        tracing::info!(
            id = record.id,
            classes = record.classes,
            sha256 = %record.sha256,
            mapped = carried.entries,
            models_remapped = carried.models.len(),
            pairs_moved = carried.pairs.rows,
            "ontology installed"
        );
        Ok(Uploaded {
            record,
            carried: (!request.is_empty()).then_some(carried),
        })
    }

    /// Every stored ontology version, newest first.
    pub async fn ontologies(&self) -> Result<Vec<OntologyRecord>, ServiceError> {
        Ok(self.store.list_ontologies().await?)
    }

    /// [`Service::ontologies`] with how many mapping entries each upload
    /// applied, by version id (absent: none).
    pub async fn ontologies_with_mappings(
        &self,
    ) -> Result<(Vec<OntologyRecord>, std::collections::HashMap<i64, u64>), ServiceError> {
        let list = self.store.list_ontologies().await?;
        let counts = self.store.iri_mapping_counts().await?;
        Ok((list, counts))
    }

    /// How many mapping entries the upload of version `id` applied.
    pub async fn iri_mapping_count(&self, id: i64) -> Result<u64, ServiceError> {
        let counts = self.store.iri_mapping_counts().await?;
        Ok(counts.get(&id).copied().unwrap_or(0))
    }

    /// A page of the IRI mapping applied when version `id` was uploaded;
    /// a 404 for an unknown version.
    pub async fn iri_mappings(
        &self,
        id: i64,
        after: Option<&str>,
        limit: i64,
    ) -> Result<Vec<crate::store::IriMapping>, ServiceError> {
        let known = self
            .store
            .list_ontologies()
            .await?
            .iter()
            .any(|r| r.id == id);
        if !known {
            return Err(ServiceError::NotFound(format!("no ontology version {id}")));
        }
        Ok(self.store.iri_mappings(id, after, limit).await?)
    }
}

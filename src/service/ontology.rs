//! Uploading an ontology version: parse, check, store as the active one,
//! rebuild the catalog on it.

use std::sync::Arc;

use sha2::{Digest, Sha256};

use super::{Service, ServiceError};
use crate::catalog::{ActiveOntology, Catalog};
use crate::ontology::{self, Format, Taxonomy};
use crate::store::{NewOntology, OntologyRecord};

/// How a format is stored in `ontologies.format`.
fn format_slug(f: Format) -> &'static str {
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

impl Service {
    /// Parses, checks and stores an ontology, and makes it the active one.
    ///
    /// Returns the stored record with the upload's warnings, which also name
    /// active models whose class the new version does not contain.
    pub async fn upload_ontology(
        &self,
        bytes: Vec<u8>,
        format: Format,
        limits: &ontology::Limits,
    ) -> Result<OntologyRecord, ServiceError> {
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
        let mut warnings = loaded.warnings;

        let record = self
            .change(async |tx, _current| -> Result<_, ServiceError> {
                let models = tx.active_models().await?;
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
                let new = new_ontology(bytes, format, &taxonomy, warnings);
                let record = tx.insert_active_ontology(&new).await?;
                let actions = tx.actions().await?;
                let catalog = Catalog::new(
                    Arc::new(ActiveOntology {
                        record: record.clone(),
                        taxonomy,
                    }),
                    models,
                    actions,
                );
                Ok((record, catalog))
            })
            .await?;
        tracing::info!(
            id = record.id,
            classes = record.classes,
            sha256 = %record.sha256,
            "ontology installed"
        );
        Ok(record)
    }

    /// Every stored ontology version, newest first.
    pub async fn ontologies(&self) -> Result<Vec<OntologyRecord>, ServiceError> {
        Ok(self.store.list_ontologies().await?)
    }
}

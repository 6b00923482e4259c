//! Carrying experience across a change of class IRIs on an ontology upload.
//!
//! The upload names old IRI -> new IRI pairs explicitly (a JSON map), asks
//! for the new document's `owl:equivalentClass` axioms to be used, or both.
//! [`resolve`] checks the pairs against the new and the active taxonomy;
//! [`apply`] rewrites, inside the upload's catalog change, everything the
//! selection path reads by class IRI: active models' object class, pair
//! counts (summed where two rows meet) and P_t states. Selections and
//! outcomes are history and keep their IRIs; the mapping itself is stored
//! with the version (`iri_mappings`).

use std::collections::{BTreeMap, HashMap, HashSet};

use super::ServiceError;
use super::catalog::ChangeTx;
use crate::ontology::Taxonomy;
use crate::store::{IriMapping, MappingOrigin, ModelRecord, ObjectKey, PairsMoved};

/// Most entries one upload's mapping may have (explicit and derived from
/// `owl:equivalentClass` together): the map is held in memory while the
/// upload runs, so it is bounded like the upload's body.
pub const MAX_IRI_MAP: usize = 100_000;

/// P_t rows read per page while states are remapped.
const STATE_PAGE: i64 = 1000;

/// How many examples of a mapping an answer shows.
pub const MAPPING_SAMPLES: usize = 20;

/// What an upload asks to carry over.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct IriMapRequest {
    /// Old IRI -> new IRI; wins over an `owl:equivalentClass` pair for the
    /// same old IRI.
    pub explicit: BTreeMap<String, String>,
    /// Map an IRI of the active version that the new one lacks to the class
    /// of the new version the document declares equivalent to it.
    pub equivalent_classes: bool,
}

impl IriMapRequest {
    /// Whether the request maps anything at all.
    pub fn is_empty(&self) -> bool {
        self.explicit.is_empty() && !self.equivalent_classes
    }
}

/// A checked mapping: every source disappears with the new version and
/// every target is one of its classes. Sorted by old IRI.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct IriMap {
    entries: Vec<IriMapping>,
    index: HashMap<String, usize>,
}

impl IriMap {
    fn new(mut entries: Vec<IriMapping>) -> Self {
        entries.sort_by(|a, b| a.old_iri.cmp(&b.old_iri));
        let index = entries
            .iter()
            .enumerate()
            .map(|(i, m)| (m.old_iri.clone(), i))
            .collect();
        IriMap { entries, index }
    }

    pub fn entries(&self) -> &[IriMapping] {
        &self.entries
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Where `iri` goes, if it is mapped.
    pub fn get(&self, iri: &str) -> Option<&str> {
        self.index
            .get(iri)
            .and_then(|&i| self.entries.get(i))
            .map(|m| m.new_iri.as_str())
    }

    /// `iri` after the mapping.
    pub fn apply<'a>(&'a self, iri: &'a str) -> &'a str {
        self.get(iri).unwrap_or(iri)
    }
}

/// Checks the request against the new taxonomy and the active one. The
/// sources the active version does not have are returned to be looked up
/// in stored experience (a mapping of an IRI nothing knows is refused).
pub fn resolve(
    request: &IriMapRequest,
    equivalents: &[(String, String)],
    new: &Taxonomy,
    active: &Taxonomy,
) -> Result<(IriMap, Vec<String>), ServiceError> {
    if request.explicit.len() > MAX_IRI_MAP {
        return Err(ServiceError::Invalid(format!(
            "iri_map has {} entries; at most {MAX_IRI_MAP} are allowed",
            request.explicit.len()
        )));
    }
    let mut entries: Vec<IriMapping> = Vec::new();
    let mut unknown_sources = Vec::new();
    for (old, target) in &request.explicit {
        if new.find(target).is_none() {
            return Err(ServiceError::Invalid(format!(
                "iri_map maps {old} to {target}, which is not a class of the uploaded ontology"
            )));
        }
        if new.find(old).is_some() {
            return Err(ServiceError::Invalid(format!(
                "iri_map maps {old}, which is still a class of the uploaded ontology: \
                 a mapping only carries IRIs that disappear"
            )));
        }
        if active.find(old).is_none() {
            unknown_sources.push(old.clone());
        }
        entries.push(IriMapping {
            old_iri: old.clone(),
            new_iri: target.clone(),
            origin: MappingOrigin::Map,
        });
    }
    if request.equivalent_classes {
        // old IRI -> the new classes declared equivalent to it.
        let mut derived: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
        for (a, b) in equivalents {
            for (class, other) in [(a, b), (b, a)] {
                let carries = new.find(class).is_some()
                    && new.find(other).is_none()
                    && active.find(other).is_some()
                    && !request.explicit.contains_key(other.as_str());
                if carries {
                    let targets = derived.entry(other.as_str()).or_default();
                    if !targets.contains(&class.as_str()) {
                        targets.push(class.as_str());
                    }
                }
            }
        }
        for (old, targets) in derived {
            if let [target] = targets[..] {
                entries.push(IriMapping {
                    old_iri: old.to_string(),
                    new_iri: target.to_string(),
                    origin: MappingOrigin::EquivalentClass,
                });
            } else {
                return Err(ServiceError::Invalid(format!(
                    "owl:equivalentClass makes {old} equivalent to {} classes of the uploaded \
                     ontology ({}); give its new IRI in iri_map",
                    targets.len(),
                    targets.join(", ")
                )));
            }
        }
    }
    if entries.len() > MAX_IRI_MAP {
        return Err(ServiceError::Invalid(format!(
            "the IRI mapping has {} entries (iri_map and owl:equivalentClass together); \
             at most {MAX_IRI_MAP} are allowed",
            entries.len()
        )));
    }
    Ok((IriMap::new(entries), unknown_sources))
}

/// What [`apply`] carried over.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Carried {
    /// Entries applied, and how many came from `owl:equivalentClass`.
    pub entries: usize,
    pub from_equivalent_classes: usize,
    /// The first [`MAPPING_SAMPLES`] entries by old IRI.
    pub sample: Vec<IriMapping>,
    /// Active models whose object class was rewritten.
    pub models: Vec<i64>,
    /// Pair counts moved to the new IRIs.
    pub pairs: PairsMoved,
    /// P_t rows moved to the new object IRI with their t.
    pub states_carried: u64,
    /// P_t rows dropped because two of them (or one and a row already
    /// stored under the new IRI) met on one object: it restarts from the
    /// prior, while the summed pair counts keep the evidence.
    pub states_dropped: u64,
    /// P_t rows of other objects whose candidate keys were renamed.
    pub states_rekeyed: u64,
}

/// The active models that would share one slot once mapped, as an error
/// naming both ids.
pub fn check_models(models: &[ModelRecord], map: &IriMap) -> Result<(), ServiceError> {
    let mut slots: HashMap<(&str, &str, &str), i64> = HashMap::new();
    for m in models {
        let slot = (
            m.action.as_str(),
            m.mode.as_str(),
            map.apply(&m.object_class),
        );
        if let Some(other) = slots.insert(slot, m.id) {
            let (first, second) = (other.min(m.id), other.max(m.id));
            return Err(ServiceError::Conflict(format!(
                "the IRI mapping would give models {first} and {second} the same slot \
                 (action '{}', mode '{}', class {}); retire one first or map it elsewhere",
                m.action, m.mode, slot.2
            )));
        }
    }
    Ok(())
}

/// Stores the mapping for version `ontology_id` and rewrites the stored
/// experience per it, inside the open change. The caller has checked the
/// map ([`resolve`], the unknown sources, [`check_models`]).
pub async fn apply(
    tx: &mut ChangeTx,
    ontology_id: i64,
    map: &IriMap,
) -> Result<Carried, ServiceError> {
    let mut carried = Carried {
        entries: map.entries.len(),
        from_equivalent_classes: map
            .entries
            .iter()
            .filter(|m| m.origin == MappingOrigin::EquivalentClass)
            .count(),
        sample: map.entries.iter().take(MAPPING_SAMPLES).cloned().collect(),
        ..Carried::default()
    };
    if map.is_empty() {
        return Ok(carried);
    }
    tx.record_iri_map(ontology_id, &map.entries).await?;
    carried.models = tx.remap_models(ontology_id).await?;
    carried.pairs = tx.remap_pairs(ontology_id).await?;
    remap_states(tx, map, &mut carried).await?;
    Ok(carried)
}

/// Moves P_t rows to their object's new IRI and renames mapped candidate
/// keys in every row, one page at a time.
///
/// Two passes: the first counts, per (action, mode, new IRI), the rows
/// that would land there (its mapped sources and a row already under it);
/// the second moves a row alone on its key and drops every row of a key
/// with more. Merging two P_t rows is ill-defined (they hold different
/// numbers of updates over different candidate sets), so the object
/// restarts from the prior.
async fn remap_states(
    tx: &mut ChangeTx,
    map: &IriMap,
    carried: &mut Carried,
) -> Result<(), ServiceError> {
    let targets: HashSet<&str> = map.entries.iter().map(|m| m.new_iri.as_str()).collect();
    let involved = |iri: &str| map.get(iri).is_some() || targets.contains(iri);
    let mut landing: HashMap<ObjectKey, u32> = HashMap::new();
    let mut after: Option<ObjectKey> = None;
    loop {
        let page = tx.states_page(after.as_ref(), STATE_PAGE).await?;
        for (key, _) in &page {
            if involved(&key.object_class) {
                let to = ObjectKey {
                    object_class: map.apply(&key.object_class).to_string(),
                    ..key.clone()
                };
                *landing.entry(to).or_default() += 1;
            }
        }
        if page.len() < STATE_PAGE as usize {
            break;
        }
        after = page.last().map(|(k, _)| k.clone());
    }
    let mut after: Option<ObjectKey> = None;
    loop {
        let page = tx.states_page(after.as_ref(), STATE_PAGE).await?;
        for (key, state) in &page {
            let target = map.get(&key.object_class);
            let to = ObjectKey {
                object_class: target.unwrap_or(&key.object_class).to_string(),
                ..key.clone()
            };
            if landing.get(&to).is_some_and(|&n| n > 1) {
                tx.delete_state(key).await?;
                carried.states_dropped += 1;
            } else if target.is_some() {
                let next = state.renamed(|k| map.get(k));
                tx.delete_state(key).await?;
                tx.put_state(&to, next.as_ref().unwrap_or(state)).await?;
                carried.states_carried += 1;
            } else if let Some(next) = state.renamed(|k| map.get(k)) {
                // A row moved here earlier in this pass has no old key left,
                // so it is never counted twice.
                tx.put_state(key, &next).await?;
                carried.states_rekeyed += 1;
            }
        }
        if page.len() < STATE_PAGE as usize {
            break;
        }
        after = page.last().map(|(k, _)| k.clone());
    }
    Ok(())
}

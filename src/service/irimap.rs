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
use crate::ontology::{Taxonomy, excerpt};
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
                "iri_map maps {} to {}, which is not a class of the uploaded ontology",
                excerpt(old),
                excerpt(target)
            )));
        }
        if new.find(old).is_some() {
            return Err(ServiceError::Invalid(format!(
                "iri_map maps {}, which is still a class of the uploaded ontology: \
                 a mapping only carries IRIs that disappear",
                excerpt(old)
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
                let shown: Vec<String> = targets.iter().take(5).map(|t| excerpt(t)).collect();
                return Err(ServiceError::Invalid(format!(
                    "owl:equivalentClass makes {} equivalent to {} classes of the uploaded \
                     ontology ({}{}); give its new IRI in iri_map",
                    excerpt(old),
                    targets.len(),
                    shown.join(", "),
                    if targets.len() > shown.len() {
                        ", …"
                    } else {
                        ""
                    }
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
                m.action,
                m.mode,
                excerpt(slot.2)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ontology::{Format, Limits, load};

    fn taxonomy(body: &str) -> crate::ontology::Loaded {
        let text = format!(
            "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
             @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
             @prefix o: <urn:old#> .\n@prefix : <urn:new#> .\n{body}\n"
        );
        match load(text.as_bytes(), Format::Turtle, &Limits::default()) {
            Ok(l) => l,
            Err(e) => panic!("{e}"),
        }
    }

    fn invalid(r: Result<(IriMap, Vec<String>), ServiceError>) -> String {
        match r {
            Err(ServiceError::Invalid(m)) => m,
            other => panic!("expected a 422, got {other:?}"),
        }
    }

    #[test]
    fn equivalences_map_disappearing_iris_and_explicit_entries_win() {
        let active =
            taxonomy("o:A a owl:Class . o:B a owl:Class . o:C a owl:Class . :Kept a owl:Class .");
        let new = taxonomy(
            ":A a owl:Class ; owl:equivalentClass o:A .\n\
             o:B owl:equivalentClass :B .\n:B a owl:Class .\n\
             :C a owl:Class ; owl:equivalentClass o:C .\n\
             :Kept a owl:Class ; owl:equivalentClass :A .\n\
             :X a owl:Class ; owl:equivalentClass o:Unknown .",
        );
        let request = IriMapRequest {
            explicit: [("urn:old#C".to_string(), "urn:new#A".to_string())].into(),
            equivalent_classes: true,
        };
        let (map, unknown) = resolve(
            &request,
            &new.equivalent_classes,
            &new.taxonomy,
            &active.taxonomy,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(unknown.is_empty());
        let got: Vec<(&str, &str, MappingOrigin)> = map
            .entries()
            .iter()
            .map(|m| (m.old_iri.as_str(), m.new_iri.as_str(), m.origin))
            .collect();
        assert_eq!(
            got,
            [
                ("urn:old#A", "urn:new#A", MappingOrigin::EquivalentClass),
                ("urn:old#B", "urn:new#B", MappingOrigin::EquivalentClass),
                ("urn:old#C", "urn:new#A", MappingOrigin::Map),
            ]
        );
        assert_eq!(map.apply("urn:old#B"), "urn:new#B");
        assert_eq!(map.apply("urn:new#Kept"), "urn:new#Kept");
        // Without the switch the axioms are not used.
        let (map, _) = resolve(
            &IriMapRequest::default(),
            &new.equivalent_classes,
            &new.taxonomy,
            &active.taxonomy,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(map.is_empty());
    }

    #[test]
    fn bad_entries_are_refused_by_iri() {
        let active = taxonomy("o:A a owl:Class .");
        let new = taxonomy(
            ":A a owl:Class ; owl:equivalentClass o:A .\n:B a owl:Class ; owl:equivalentClass o:A .",
        );
        let explicit = |old: &str, new_iri: &str| IriMapRequest {
            explicit: [(old.to_string(), new_iri.to_string())].into(),
            equivalent_classes: false,
        };
        let r = |req: &IriMapRequest| {
            resolve(
                req,
                &new.equivalent_classes,
                &new.taxonomy,
                &active.taxonomy,
            )
        };
        assert!(invalid(r(&explicit("urn:old#A", "urn:new#Z"))).contains("urn:new#Z"));
        assert!(
            invalid(r(&explicit("urn:new#B", "urn:new#A"))).contains("urn:new#B, which is still")
        );
        let ambiguous = invalid(r(&IriMapRequest {
            equivalent_classes: true,
            ..IriMapRequest::default()
        }));
        assert!(
            ambiguous.contains("urn:old#A equivalent to 2 classes"),
            "{ambiguous}"
        );
        // An explicit entry settles it.
        assert!(
            r(&IriMapRequest {
                equivalent_classes: true,
                ..explicit("urn:old#A", "urn:new#B")
            })
            .is_ok()
        );
        // A source the active version lacks is for the store to look up.
        let (_, unknown) =
            r(&explicit("urn:old#Gone", "urn:new#A")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(unknown, ["urn:old#Gone"]);
    }

    #[test]
    fn two_models_on_one_mapped_slot_conflict_by_id() {
        let model = |id: i64, action: &str, class: &str| ModelRecord {
            id,
            action: action.into(),
            mode: "default".into(),
            object_class: class.into(),
            name: String::new(),
            parameters: serde_json::Value::Null,
            uri: None,
            training_executions: 0,
            training_successes: 0,
            promoted_from: None,
            lineage: id,
            created_at: String::new(),
            retired_at: None,
        };
        let map = IriMap::new(vec![IriMapping {
            old_iri: "urn:old#A".into(),
            new_iri: "urn:new#A".into(),
            origin: MappingOrigin::Map,
        }]);
        let apart = [
            model(1, "grasp", "urn:old#A"),
            model(2, "push", "urn:new#A"),
        ];
        assert!(check_models(&apart, &map).is_ok());
        let meet = [
            model(7, "grasp", "urn:new#A"),
            model(3, "grasp", "urn:old#A"),
        ];
        match check_models(&meet, &map) {
            Err(ServiceError::Conflict(m)) => assert!(m.contains("models 3 and 7"), "{m}"),
            other => panic!("{other:?}"),
        }
    }
}

//! The in-memory view a request works from: the active taxonomy, the active
//! models indexed per (action, mode) by taxonomy class, and each action's
//! hyperparameters.
//!
//! A [`Catalog`] is immutable; changes build a new one and swap it in
//! atomically ([`Knowledge::publish`]), so a selection never queries the
//! hierarchy in SQL and never sees a half-applied change.

use std::collections::{BTreeSet, HashMap};
use std::sync::{Arc, RwLock};

use crate::ontology::{ClassId, ClassSet, Taxonomy};
use crate::store::{ActionRecord, ModelLineage, ModelRecord, OntologyRecord};
use crate::suitability::{Hyperparameters, Policy};

/// The active ontology version and its taxonomy.
#[derive(Debug)]
pub struct ActiveOntology {
    pub record: OntologyRecord,
    pub taxonomy: Taxonomy,
    /// The IRI mapping the upload of this version applied (old IRI -> new
    /// IRI; empty without one), so that an outcome reported now for a
    /// selection made before that upload counts under the new IRI. At most
    /// an upload's bound of entries (100,000).
    pub carried: HashMap<String, String>,
}

impl ActiveOntology {
    /// `iri` as this version's upload carried it: the new IRI of a mapped
    /// old one, any other IRI unchanged.
    pub fn carried<'a>(&'a self, iri: &'a str) -> &'a str {
        self.carried.get(iri).map_or(iri, String::as_str)
    }
}

/// Active models of one (action, mode).
#[derive(Debug, Default, Clone, PartialEq)]
pub struct ModelGroup {
    /// Classes of the active taxonomy that have a model.
    pub classes: ClassSet,
    by_class: HashMap<ClassId, Arc<ModelRecord>>,
    /// Models whose class is not in the active taxonomy (kept, not usable),
    /// by id.
    pub unresolved: Vec<Arc<ModelRecord>>,
}

impl ModelGroup {
    /// The active model for a class, if it has one.
    pub fn model(&self, class: ClassId) -> Option<&Arc<ModelRecord>> {
        self.by_class.get(&class)
    }

    pub fn is_empty(&self) -> bool {
        self.by_class.is_empty() && self.unresolved.is_empty()
    }

    /// Active models, those outside the active taxonomy included.
    pub fn len(&self) -> usize {
        self.by_class.len() + self.unresolved.len()
    }

    fn insert(&mut self, taxonomy: &Taxonomy, model: Arc<ModelRecord>) {
        match taxonomy.find(&model.object_class) {
            Some(c) => {
                self.classes.insert(c);
                self.by_class.insert(c, model);
            }
            None => {
                let at = self.unresolved.partition_point(|m| m.id < model.id);
                self.unresolved.insert(at, model);
            }
        }
    }

    fn remove(&mut self, taxonomy: &Taxonomy, model: &ModelRecord) {
        match taxonomy.find(&model.object_class) {
            Some(c) => {
                if self.by_class.get(&c).is_some_and(|m| m.id == model.id) {
                    self.by_class.remove(&c);
                    self.classes.remove(c);
                }
            }
            None => self.unresolved.retain(|m| m.id != model.id),
        }
    }
}

/// Everything a request needs from memory.
///
/// Groups are shared between catalogs: a model change copies the small
/// action and mode maps and rebuilds only the one group it touches, so its
/// cost follows that group's size, never the taxonomy's.
#[derive(Debug)]
pub struct Catalog {
    pub ontology: Arc<ActiveOntology>,
    /// action -> mode -> group, so lookups by &str need no allocation.
    groups: HashMap<String, HashMap<String, Arc<ModelGroup>>>,
    actions: Arc<HashMap<String, ActionRecord>>,
    /// action -> mode -> model id -> lineage, for every model ever
    /// registered, retired ones included: the modes an action knows and the
    /// lineage an outcome naming a model counts for. Per (action, mode) like
    /// the groups, so a registration copies one group's map; models are few
    /// (each is a learned policy), so this is small beside the taxonomy.
    registered: Registry,
}

type Registry = HashMap<String, HashMap<String, Arc<HashMap<i64, i64>>>>;

/// The mode every action in use has, whether or not a model names it.
pub const DEFAULT_MODE: &str = "default";

static EMPTY_GROUP: std::sync::LazyLock<ModelGroup> = std::sync::LazyLock::new(ModelGroup::default);

impl Catalog {
    /// The full build, for start-up and an ontology change: every active
    /// model is resolved against the taxonomy; `registered` is every model
    /// ever registered, active or retired.
    pub fn new(
        ontology: Arc<ActiveOntology>,
        models: Vec<ModelRecord>,
        actions: Vec<ActionRecord>,
        registered: Vec<ModelLineage>,
    ) -> Catalog {
        let mut known: HashMap<String, HashMap<String, HashMap<i64, i64>>> = HashMap::new();
        // The active models are registered models too; taking them here as
        // well keeps a caller that passes only those consistent.
        let all = registered
            .into_iter()
            .chain(models.iter().map(ModelLineage::from));
        for m in all {
            known
                .entry(m.action)
                .or_default()
                .entry(m.mode)
                .or_default()
                .insert(m.id, m.lineage);
        }
        let registered = known
            .into_iter()
            .map(|(a, modes)| {
                (
                    a,
                    modes
                        .into_iter()
                        .map(|(m, ids)| (m, Arc::new(ids)))
                        .collect(),
                )
            })
            .collect();
        let taxonomy = &ontology.taxonomy;
        let mut groups: HashMap<String, HashMap<String, ModelGroup>> = HashMap::new();
        for m in models {
            let group = groups
                .entry(m.action.clone())
                .or_default()
                .entry(m.mode.clone())
                .or_default();
            group.insert(taxonomy, Arc::new(m));
        }
        let groups = groups
            .into_iter()
            .map(|(a, modes)| {
                (
                    a,
                    modes.into_iter().map(|(m, g)| (m, Arc::new(g))).collect(),
                )
            })
            .collect();
        let actions = actions.into_iter().map(|a| (a.action.clone(), a)).collect();
        Catalog {
            ontology,
            groups,
            actions: Arc::new(actions),
            registered,
        }
    }

    /// Every model this catalog knows of, active or retired, by id: what a
    /// rebuild on another ontology or other actions passes on.
    pub fn registered(&self) -> Vec<ModelLineage> {
        let mut out: Vec<ModelLineage> = self
            .registered
            .iter()
            .flat_map(|(action, modes)| {
                modes.iter().flat_map(move |(mode, ids)| {
                    ids.iter().map(move |(&id, &lineage)| ModelLineage {
                        id,
                        action: action.clone(),
                        mode: mode.clone(),
                        lineage,
                    })
                })
            })
            .collect();
        out.sort_unstable_by_key(|m| m.id);
        out
    }

    /// The lineage of model `id` of (action, mode), active or retired;
    /// `None` for an id no model of that group has.
    pub fn lineage_of(&self, action: &str, mode: &str, id: i64) -> Option<i64> {
        self.registered
            .get(action)
            .and_then(|modes| modes.get(mode))
            .and_then(|ids| ids.get(&id))
            .copied()
    }

    /// Whether `mode` is known for `action`: `default` always is (for an
    /// action in use), any other mode once a model of the action, active or
    /// retired, was registered in it.
    pub fn mode_known(&self, action: &str, mode: &str) -> bool {
        mode == DEFAULT_MODE
            || self
                .registered
                .get(action)
                .is_some_and(|modes| modes.contains_key(mode))
    }

    /// The known modes of `action`, `default` included, in byte order.
    pub fn modes_of(&self, action: &str) -> BTreeSet<&str> {
        let mut modes: BTreeSet<&str> = self
            .registered
            .get(action)
            .map(|m| m.keys().map(String::as_str).collect())
            .unwrap_or_default();
        modes.insert(DEFAULT_MODE);
        modes
    }

    /// Whether `mode` is known for some action in use.
    pub fn mode_known_anywhere(&self, mode: &str) -> bool {
        self.actions_in_use()
            .into_iter()
            .any(|a| self.mode_known(a, mode))
    }

    /// The known modes of every action in use, in byte order.
    pub fn all_modes(&self) -> BTreeSet<&str> {
        self.actions_in_use()
            .into_iter()
            .flat_map(|a| self.modes_of(a))
            .collect()
    }

    /// This catalog with `model` registered, and the model `retired` in its
    /// place (if any) gone: what [`Catalog::new`] would build from the
    /// stored models after the registration.
    pub fn with_model(&self, model: ModelRecord, retired: Option<i64>) -> Catalog {
        let (action, mode) = (model.action.clone(), model.mode.clone());
        let (id, lineage) = (model.id, model.lineage);
        let mut next = self.changing(&action, &mode, |group, taxonomy| {
            if let Some(id) = retired {
                let class = group
                    .by_class
                    .iter()
                    .find(|(_, m)| m.id == id)
                    .map(|(&c, _)| c);
                if let Some(c) = class {
                    group.by_class.remove(&c);
                    group.classes.remove(c);
                }
                group.unresolved.retain(|m| m.id != id);
            }
            group.insert(taxonomy, Arc::new(model));
        });
        let ids = next
            .registered
            .entry(action)
            .or_default()
            .entry(mode)
            .or_default();
        Arc::make_mut(ids).insert(id, lineage);
        next
    }

    /// This catalog with several new models (each in its own group).
    pub fn with_models(&self, models: impl IntoIterator<Item = ModelRecord>) -> Catalog {
        let mut next = Catalog {
            ontology: Arc::clone(&self.ontology),
            groups: self.groups.clone(),
            actions: Arc::clone(&self.actions),
            registered: self.registered.clone(),
        };
        for m in models {
            next = next.with_model(m, None);
        }
        next
    }

    /// This catalog without `model` (just retired); unchanged if it was not
    /// active.
    pub fn without_model(&self, model: &ModelRecord) -> Catalog {
        self.changing(&model.action, &model.mode, |group, taxonomy| {
            group.remove(taxonomy, model)
        })
    }

    /// A copy sharing every group but (action, mode), which `change` edits;
    /// an emptied group is dropped, as [`Catalog::new`] would not have it.
    fn changing(
        &self,
        action: &str,
        mode: &str,
        change: impl FnOnce(&mut ModelGroup, &Taxonomy),
    ) -> Catalog {
        let mut groups = self.groups.clone();
        let mut group: ModelGroup = groups
            .get(action)
            .and_then(|modes| modes.get(mode))
            .map(|g| ModelGroup::clone(g))
            .unwrap_or_default();
        change(&mut group, &self.ontology.taxonomy);
        if group.is_empty() {
            if let Some(modes) = groups.get_mut(action) {
                modes.remove(mode);
                if modes.is_empty() {
                    groups.remove(action);
                }
            }
        } else {
            groups
                .entry(action.to_string())
                .or_default()
                .insert(mode.to_string(), Arc::new(group));
        }
        Catalog {
            ontology: Arc::clone(&self.ontology),
            groups,
            actions: Arc::clone(&self.actions),
            registered: self.registered.clone(),
        }
    }

    pub fn taxonomy(&self) -> &Taxonomy {
        &self.ontology.taxonomy
    }

    /// The active models of (action, mode); empty when there are none.
    pub fn group(&self, action: &str, mode: &str) -> &ModelGroup {
        self.groups
            .get(action)
            .and_then(|modes| modes.get(mode))
            .map_or(&EMPTY_GROUP, |g| g)
    }

    /// Every (action, mode) with active models.
    pub fn groups(&self) -> impl Iterator<Item = (&str, &str, &ModelGroup)> {
        self.groups.iter().flat_map(|(a, modes)| {
            modes
                .iter()
                .map(move |(m, g)| (a.as_str(), m.as_str(), &**g))
        })
    }

    /// The stored hyperparameters of an action, or the paper's defaults.
    pub fn hyper(&self, action: &str) -> Hyperparameters {
        self.actions
            .get(action)
            .map(|a| a.hyper)
            .unwrap_or_default()
    }

    /// The stored selection policy of an action, or `paper`.
    pub fn policy(&self, action: &str) -> Policy {
        self.actions
            .get(action)
            .map(|a| a.policy)
            .unwrap_or_default()
    }

    pub fn action(&self, action: &str) -> Option<&ActionRecord> {
        self.actions.get(action)
    }

    /// Actions with stored hyperparameters, in no particular order.
    pub fn actions(&self) -> impl Iterator<Item = &ActionRecord> {
        self.actions.values()
    }

    /// Whether an action is in use: it has stored hyperparameters or an
    /// active model (what `GET /v1/actions` lists).
    pub fn action_in_use(&self, action: &str) -> bool {
        self.actions.contains_key(action) || self.groups.contains_key(action)
    }

    /// Every action in use, by name, each once.
    pub fn actions_in_use(&self) -> std::collections::BTreeSet<&str> {
        self.actions
            .keys()
            .chain(self.groups.keys())
            .map(String::as_str)
            .collect()
    }
}

/// The swappable current [`Catalog`] and the catalog version it was built
/// at.
///
/// A change to what the catalog holds (ontology, models, actions) runs
/// through [`crate::service::catalog::change`] and nowhere else: lock,
/// write, build the next catalog, commit, [`Knowledge::publish`], unlock.
/// On a database shared by replicas, a change made by another replica is
/// picked up by [`crate::service::Service::refresh_catalog`], which
/// publishes a catalog rebuilt from the stored rows.
#[derive(Debug)]
pub struct Knowledge {
    current: RwLock<Current>,
    changes: tokio::sync::Mutex<()>,
    /// One rebuild from the database at a time: requests that find the
    /// catalog stale wait for it rather than each reading the rows.
    reloads: tokio::sync::Mutex<()>,
}

#[derive(Debug)]
struct Current {
    catalog: Arc<Catalog>,
    version: u64,
}

impl Knowledge {
    /// A catalog at version 0 (the version only matters on a shared
    /// database, where [`Knowledge::at`] is used).
    pub fn new(catalog: Catalog) -> Self {
        Self::at(catalog, 0)
    }

    /// A catalog built from the rows of catalog version `version`.
    pub fn at(catalog: Catalog, version: u64) -> Self {
        Self {
            current: RwLock::new(Current {
                catalog: Arc::new(catalog),
                version,
            }),
            changes: tokio::sync::Mutex::new(()),
            reloads: tokio::sync::Mutex::new(()),
        }
    }

    /// Serialises catalog changes; take it before the write transaction and
    /// keep it until after [`Knowledge::publish`].
    pub async fn lock_changes(&self) -> tokio::sync::MutexGuard<'_, ()> {
        self.changes.lock().await
    }

    /// Serialises rebuilds from the database.
    pub async fn lock_reloads(&self) -> tokio::sync::MutexGuard<'_, ()> {
        self.reloads.lock().await
    }

    /// The current catalog; holding it never blocks a swap.
    pub fn snapshot(&self) -> Arc<Catalog> {
        Arc::clone(&self.read().catalog)
    }

    /// The catalog version the current catalog was built at.
    pub fn version(&self) -> u64 {
        self.read().version
    }

    /// The current catalog with the version it was built at, read together.
    pub fn snapshot_at(&self) -> (Arc<Catalog>, u64) {
        let current = self.read();
        (Arc::clone(&current.catalog), current.version)
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, Current> {
        // A panic while swapping cannot leave a half-written value.
        match self.current.read() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        }
    }

    /// Swaps in `catalog`, keeping the version.
    pub fn replace(&self, catalog: Catalog) {
        let new = Arc::new(catalog);
        match self.current.write() {
            Ok(mut g) => g.catalog = new,
            Err(poisoned) => poisoned.into_inner().catalog = new,
        }
    }

    /// Swaps in `catalog`, built at `version`, unless the current one is
    /// newer: a rebuild from the database and a local change may finish in
    /// either order, and the catalog must never go back. Returns whether it
    /// was swapped in.
    pub fn publish(&self, catalog: Catalog, version: u64) -> bool {
        let mut g = match self.current.write() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        if version < g.version {
            return false;
        }
        *g = Current {
            catalog: Arc::new(catalog),
            version,
        };
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ontology::{Format, Limits, load};

    fn ontology() -> Arc<ActiveOntology> {
        let bytes = include_bytes!("../ontologies/household.owl");
        let taxonomy = load(bytes, Format::RdfXml, &Limits::default())
            .expect("household loads")
            .taxonomy;
        Arc::new(ActiveOntology {
            carried: HashMap::new(),
            record: OntologyRecord {
                id: 1,
                sha256: String::new(),
                format: "rdfxml".into(),
                classes: 0,
                subclass_edges: 0,
                max_depth: 0,
                multi_parent_classes: 0,
                warnings: Vec::new(),
                active: true,
                created_at: String::new(),
            },
            taxonomy,
        })
    }

    fn model(id: i64, action: &str, mode: &str, class: &str) -> ModelRecord {
        ModelRecord {
            id,
            action: action.into(),
            mode: mode.into(),
            object_class: format!("https://suitgraph.dev/ontologies/household#{class}"),
            name: format!("m{id}"),
            parameters: serde_json::Value::Null,
            uri: None,
            training_executions: 0,
            training_successes: 0,
            promoted_from: None,
            lineage: id,
            created_at: String::new(),
            retired_at: None,
        }
    }

    /// Every group, keyed and sorted, for comparing two catalogs.
    fn groups(c: &Catalog) -> Vec<(String, String, ModelGroup)> {
        let mut v: Vec<_> = c
            .groups()
            .map(|(a, m, g)| (a.to_string(), m.to_string(), g.clone()))
            .collect();
        v.sort_by(|x, y| (&x.0, &x.1).cmp(&(&y.0, &y.1)));
        v
    }

    #[test]
    fn incremental_changes_match_a_full_rebuild() {
        let o = ontology();
        let base = vec![
            model(1, "grasp", "default", "Apple"),
            model(2, "grasp", "default", "Orange"),
            model(3, "grasp", "side", "Apple"),
            model(4, "pour", "default", "Mug"),
            model(5, "grasp", "default", "NotInTheOntology"),
        ];
        let mut active = base.clone();
        let mut c = Catalog::new(Arc::clone(&o), base, Vec::new(), Vec::new());
        let check = |c: &Catalog, active: &[ModelRecord]| {
            let full = Catalog::new(Arc::clone(&o), active.to_vec(), Vec::new(), Vec::new());
            assert_eq!(groups(c), groups(&full));
            assert!(Arc::ptr_eq(&c.ontology, &full.ontology));
        };
        // A new class in an existing group, and a new group.
        c = c.with_model(model(6, "grasp", "default", "Banana"), None);
        active.push(model(6, "grasp", "default", "Banana"));
        check(&c, &active);
        c = c.with_model(model(7, "wipe", "default", "Apple"), None);
        active.push(model(7, "wipe", "default", "Apple"));
        check(&c, &active);
        // Replacing the Apple model retires 1.
        c = c.with_model(model(8, "grasp", "default", "Apple"), Some(1));
        active.retain(|m| m.id != 1);
        active.push(model(8, "grasp", "default", "Apple"));
        check(&c, &active);
        let apple = o.taxonomy.lookup("Apple").expect("Apple");
        assert_eq!(
            c.group("grasp", "default").model(apple).map(|m| m.id),
            Some(8)
        );
        // An unresolved model, retired; a retired model again changes nothing.
        c = c.with_model(model(9, "grasp", "default", "Elsewhere"), None);
        active.push(model(9, "grasp", "default", "Elsewhere"));
        check(&c, &active);
        let m5 = model(5, "grasp", "default", "NotInTheOntology");
        c = c.without_model(&m5).without_model(&m5);
        active.retain(|m| m.id != 5);
        check(&c, &active);
        // Emptying a group drops it, like a rebuild would.
        c = c.without_model(&model(4, "pour", "default", "Mug"));
        active.retain(|m| m.id != 4);
        check(&c, &active);
        assert!(c.groups().all(|(a, _, _)| a != "pour"));
        assert!(c.group("pour", "default").classes.is_empty());
        // Promotion registers several at once.
        let promoted = [
            model(10, "grasp", "default", "Fruit"),
            model(11, "grasp", "side", "Fruit"),
        ];
        c = c.with_models(promoted.clone());
        active.extend(promoted);
        check(&c, &active);
    }

    #[test]
    fn modes_and_lineages_are_known_for_every_model_ever_registered() {
        let o = ontology();
        let retired = ModelLineage {
            id: 1,
            action: "grasp".into(),
            mode: "side".into(),
            lineage: 1,
        };
        let active = model(2, "grasp", "default", "Apple");
        let c = Catalog::new(
            Arc::clone(&o),
            vec![active.clone()],
            Vec::new(),
            vec![retired.clone()],
        );
        assert!(c.mode_known("grasp", "default"));
        assert!(c.mode_known("grasp", "side"), "a retired model's mode");
        assert!(!c.mode_known("grasp", "top"));
        assert!(c.mode_known("pour", "default"), "default is always known");
        assert!(!c.mode_known("pour", "side"), "modes are per action");
        assert_eq!(
            c.modes_of("grasp").into_iter().collect::<Vec<_>>(),
            ["default", "side"]
        );
        assert_eq!(c.lineage_of("grasp", "side", 1), Some(1));
        assert_eq!(c.lineage_of("grasp", "default", 1), None);

        // A replacement that carried model 2's evidence, in a new mode.
        let mut top = model(3, "grasp", "top", "Apple");
        top.lineage = 2;
        let next = c.with_model(top.clone(), None);
        assert!(next.mode_known("grasp", "top") && !c.mode_known("grasp", "top"));
        assert_eq!(next.lineage_of("grasp", "top", 3), Some(2));
        let next = next.without_model(&top);
        assert!(next.mode_known("grasp", "top"), "retiring keeps the mode");
        let full = Catalog::new(o, vec![active], Vec::new(), next.registered());
        assert_eq!(full.registered(), next.registered());
        assert_eq!(
            next.registered()
                .iter()
                .map(|m| (m.id, m.lineage))
                .collect::<Vec<_>>(),
            [(1, 1), (2, 2), (3, 2)]
        );
    }

    #[test]
    fn untouched_groups_are_shared_not_copied() {
        let c = Catalog::new(
            ontology(),
            vec![
                model(1, "grasp", "default", "Apple"),
                model(2, "pour", "default", "Mug"),
            ],
            Vec::new(),
            Vec::new(),
        );
        let next = c.with_model(model(3, "grasp", "default", "Orange"), None);
        let pour = |c: &Catalog| Arc::clone(&c.groups["pour"]["default"]);
        let grasp = |c: &Catalog| Arc::clone(&c.groups["grasp"]["default"]);
        assert!(Arc::ptr_eq(&pour(&c), &pour(&next)));
        assert!(!Arc::ptr_eq(&grasp(&c), &grasp(&next)));
        assert!(Arc::ptr_eq(&c.actions, &next.actions));
        assert_eq!(c.group("grasp", "default").classes.len(), 1);
        assert_eq!(next.group("grasp", "default").classes.len(), 2);
    }

    #[test]
    fn a_catalog_never_goes_back_to_an_older_version() {
        let o = ontology();
        let one = vec![model(1, "grasp", "default", "Apple")];
        let k = Knowledge::at(
            Catalog::new(Arc::clone(&o), Vec::new(), Vec::new(), Vec::new()),
            3,
        );
        assert!(k.publish(
            Catalog::new(Arc::clone(&o), one.clone(), Vec::new(), Vec::new()),
            5
        ));
        // A rebuild that read version 4 finishing after the change at 5.
        assert!(!k.publish(
            Catalog::new(Arc::clone(&o), Vec::new(), Vec::new(), Vec::new()),
            4
        ));
        assert_eq!(k.version(), 5);
        assert_eq!(k.snapshot().group("grasp", "default").len(), 1);
        assert!(k.publish(Catalog::new(o, Vec::new(), Vec::new(), Vec::new()), 5));
        assert!(k.snapshot().group("grasp", "default").is_empty());
    }
}

//! The in-memory view a request works from: the active taxonomy, the active
//! models indexed per (action, mode) by taxonomy class, and each action's
//! hyperparameters.
//!
//! A [`Catalog`] is immutable; changes build a new one and swap it in
//! atomically ([`Knowledge::replace`]), so a selection never queries the
//! hierarchy in SQL and never sees a half-applied change.

use std::collections::HashMap;
use std::sync::{Arc, RwLock};

use crate::ontology::{ClassId, ClassSet, Taxonomy};
use crate::store::{ActionRecord, ModelRecord, OntologyRecord};
use crate::suitability::Hyperparameters;

/// The active ontology version and its taxonomy.
#[derive(Debug)]
pub struct ActiveOntology {
    pub record: OntologyRecord,
    pub taxonomy: Taxonomy,
}

/// Active models of one (action, mode).
#[derive(Debug, Default)]
pub struct ModelGroup {
    /// Classes of the active taxonomy that have a model.
    pub classes: ClassSet,
    by_class: HashMap<ClassId, Arc<ModelRecord>>,
    /// Models whose class is not in the active taxonomy (kept, not usable).
    pub unresolved: Vec<Arc<ModelRecord>>,
}

impl ModelGroup {
    /// The active model for a class, if it has one.
    pub fn model(&self, class: ClassId) -> Option<&Arc<ModelRecord>> {
        self.by_class.get(&class)
    }
}

/// Everything a request needs from memory.
#[derive(Debug)]
pub struct Catalog {
    pub ontology: Arc<ActiveOntology>,
    /// action -> mode -> group, so lookups by &str need no allocation.
    groups: HashMap<String, HashMap<String, ModelGroup>>,
    actions: HashMap<String, ActionRecord>,
}

static EMPTY_GROUP: std::sync::LazyLock<ModelGroup> = std::sync::LazyLock::new(ModelGroup::default);

impl Catalog {
    pub fn new(
        ontology: Arc<ActiveOntology>,
        models: Vec<ModelRecord>,
        actions: Vec<ActionRecord>,
    ) -> Catalog {
        let taxonomy = &ontology.taxonomy;
        let mut members: HashMap<(String, String), Vec<Arc<ModelRecord>>> = HashMap::new();
        for m in models {
            members
                .entry((m.action.clone(), m.mode.clone()))
                .or_default()
                .push(Arc::new(m));
        }
        let mut groups: HashMap<String, HashMap<String, ModelGroup>> = HashMap::new();
        for ((action, mode), ms) in members {
            let mut group = ModelGroup::default();
            for m in ms {
                match taxonomy.lookup(&m.object_class) {
                    Ok(c) if taxonomy.iri(c) == m.object_class => {
                        group.by_class.insert(c, m);
                    }
                    _ => group.unresolved.push(m),
                }
            }
            group.classes = ClassSet::new(group.by_class.keys().copied());
            groups.entry(action).or_default().insert(mode, group);
        }
        let actions = actions.into_iter().map(|a| (a.action.clone(), a)).collect();
        Catalog {
            ontology,
            groups,
            actions,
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
            .unwrap_or(&EMPTY_GROUP)
    }

    /// Every (action, mode) with active models.
    pub fn groups(&self) -> impl Iterator<Item = (&str, &str, &ModelGroup)> {
        self.groups
            .iter()
            .flat_map(|(a, modes)| modes.iter().map(move |(m, g)| (a.as_str(), m.as_str(), g)))
    }

    /// The stored hyperparameters of an action, or the paper's defaults.
    pub fn hyper(&self, action: &str) -> Hyperparameters {
        self.actions
            .get(action)
            .map(|a| a.hyper)
            .unwrap_or_default()
    }

    pub fn action(&self, action: &str) -> Option<&ActionRecord> {
        self.actions.get(action)
    }
}

/// The swappable current [`Catalog`].
///
/// A change to what the catalog holds (ontology, models, actions) runs
/// through [`crate::service::catalog::change`] and nowhere else: lock,
/// write, build the next catalog, commit, [`Knowledge::replace`], unlock.
#[derive(Debug)]
pub struct Knowledge {
    current: RwLock<Arc<Catalog>>,
    changes: tokio::sync::Mutex<()>,
}

impl Knowledge {
    pub fn new(catalog: Catalog) -> Self {
        Self {
            current: RwLock::new(Arc::new(catalog)),
            changes: tokio::sync::Mutex::new(()),
        }
    }

    /// Serialises catalog changes; take it before the write transaction and
    /// keep it until after [`Knowledge::replace`].
    pub async fn lock_changes(&self) -> tokio::sync::MutexGuard<'_, ()> {
        self.changes.lock().await
    }

    /// The current catalog; holding it never blocks a swap.
    pub fn snapshot(&self) -> Arc<Catalog> {
        match self.current.read() {
            Ok(g) => Arc::clone(&g),
            // A panic while swapping cannot leave a half-written Arc.
            Err(poisoned) => Arc::clone(&poisoned.into_inner()),
        }
    }

    pub fn replace(&self, catalog: Catalog) {
        let new = Arc::new(catalog);
        match self.current.write() {
            Ok(mut g) => *g = new,
            Err(poisoned) => *poisoned.into_inner() = new,
        }
    }
}

//! The read views: lists, the dashboards (suitability, robots), the
//! taxonomy standing, C_o with its counts, the histogram and the export.
//!
//! Each view takes one catalog snapshot and returns it with its answer, so
//! the caller renders class names from the same ontology the view was
//! computed on. Views compute exact posterior means and never sample or
//! write: looking never changes what a robot gets next.

use std::collections::{BTreeSet, HashMap};
use std::sync::Arc;

use super::actions::{require_action, require_mode, require_mode_anywhere};
use super::explain;
use super::heuristics::{Assessed, assess_cluster};
use super::{Service, ServiceError, resolve};
use crate::catalog::{Catalog, ModelGroup};
use crate::ontology::{ClassId, LookupError};
use crate::store::{
    Bucket, BucketCounts, ByLineage, ExportFilter, ExportRow, GroupKey, GroupSnapshot,
    HistogramQuery, ModelFilter, ModelRecord, ObjectKey, OutcomeFilter, OutcomeRecord, PairFilter,
    PairKey, RobotActivity, RobotPage, SelectionFilter, SelectionRecord, Store,
};
use crate::suitability::{
    BetaParams, Counts, Hyperparameters, SpecificationReason, SuitabilityState, best_generalising,
    specification,
};

/// Page size of every list when none is asked for.
pub const DEFAULT_LIMIT: i64 = 100;
/// Largest page size of every list.
pub const MAX_LIMIT: i64 = 1000;

/// Which page of an id-ordered list to read: the ids after a cursor, at
/// most `limit` of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Paging {
    after_id: i64,
    limit: i64,
    newest_first: bool,
}

impl Paging {
    /// `limit` 1 to [`MAX_LIMIT`] (default [`DEFAULT_LIMIT`]), after the id
    /// a cursor named (0: from the start).
    pub fn new(limit: Option<i64>, after_id: i64) -> Result<Paging, ServiceError> {
        Ok(Paging {
            after_id,
            limit: Paging::limit_of(limit)?,
            newest_first: false,
        })
    }

    /// The same page counted from the newest id down: the cursor's id is
    /// then the one to continue below.
    pub fn newest_first(self, newest_first: bool) -> Paging {
        Paging {
            newest_first,
            ..self
        }
    }

    /// Checks a page size, for lists that are not ordered by id.
    pub fn limit_of(limit: Option<i64>) -> Result<i64, ServiceError> {
        match limit {
            None => Ok(DEFAULT_LIMIT),
            Some(l) if (1..=MAX_LIMIT).contains(&l) => Ok(l),
            Some(l) => Err(ServiceError::Malformed(format!(
                "'limit' must be between 1 and {MAX_LIMIT}, got {l}"
            ))),
        }
    }

    pub fn limit(&self) -> i64 {
        self.limit
    }

    pub fn after_id(&self) -> i64 {
        self.after_id
    }

    /// Rows to ask the store for: one more than the page, which tells
    /// whether another page follows without a count query.
    fn fetch(&self) -> i64 {
        self.limit + 1
    }

    fn cut<T>(&self, mut rows: Vec<T>, id: impl Fn(&T) -> i64) -> Paged<T> {
        let limit = usize::try_from(self.limit).unwrap_or(usize::MAX);
        let more = rows.len() > limit;
        rows.truncate(limit);
        Paged {
            next_after: if more { rows.last().map(id) } else { None },
            items: rows,
        }
    }
}

/// One page of an id-ordered list.
#[derive(Debug, Clone, PartialEq)]
pub struct Paged<T> {
    pub items: Vec<T>,
    /// The id to continue after, when another page follows.
    pub next_after: Option<i64>,
}

/// A class reference used as a list filter, as an IRI. An IRI the active
/// ontology does not contain still filters (experience of a class of an
/// earlier ontology is kept); a name must resolve.
pub fn filter_class(
    catalog: &Catalog,
    field: &str,
    reference: Option<&str>,
) -> Result<Option<String>, ServiceError> {
    let Some(reference) = reference else {
        return Ok(None);
    };
    let t = catalog.taxonomy();
    match t.lookup(reference) {
        Ok(c) => Ok(Some(t.iri(c).to_string())),
        Err(LookupError::Unknown { .. })
            if reference.contains("://") || reference.starts_with("urn:") =>
        {
            Ok(Some(reference.to_string()))
        }
        Err(_) => Ok(Some(t.iri(resolve(catalog, field, reference)?).to_string())),
    }
}

/// Filters of the selection list; names are already checked.
#[derive(Debug, Clone, Default)]
pub struct SelectionQuery {
    pub action: Option<String>,
    pub mode: Option<String>,
    /// IRI or unique local name.
    pub object_class: Option<String>,
    pub robot_id: Option<String>,
    pub pending: Option<bool>,
}

/// Filters of the model list; names are already checked.
#[derive(Debug, Clone, Default)]
pub struct ModelQuery {
    pub action: Option<String>,
    pub mode: Option<String>,
    /// IRI or unique local name.
    pub object_class: Option<String>,
    pub include_retired: bool,
}

/// Filters of the outcome list; names are already checked.
#[derive(Debug, Clone, Default)]
pub struct OutcomeQuery {
    pub action: Option<String>,
    pub mode: Option<String>,
    /// IRI or unique local name.
    pub object_class: Option<String>,
    /// IRI or unique local name.
    pub model_class: Option<String>,
    pub robot_id: Option<String>,
    /// RFC 3339 UTC in the stored format (milliseconds, `Z`).
    pub since: Option<String>,
}

/// A page of a list with the catalog its class filters were resolved on.
#[derive(Debug)]
pub struct Listed<T> {
    pub catalog: Arc<Catalog>,
    pub page: Paged<T>,
}

/// C_o of `o` with the counts of a group snapshot.
fn assess_in(
    catalog: &Catalog,
    group: &ModelGroup,
    hyper: &Hyperparameters,
    o: ClassId,
    counts: &HashMap<(String, String), ByLineage>,
) -> Vec<Assessed> {
    // The map is keyed by owned pairs; one reusable key avoids an
    // allocation per lookup.
    let mut key = (catalog.taxonomy().iri(o).to_string(), String::new());
    assess_cluster(catalog, group, hyper, o, |m, lineage| {
        key.1.clear();
        key.1.push_str(m);
        counts
            .get(&key)
            .map_or_else(Counts::default, |p| p.of(lineage))
    })
}

/// A candidate of an object's standing.
#[derive(Debug, Clone, Copy)]
pub struct StandingCandidate {
    pub assessed: Assessed,
    /// The stored P_t(õ | o) carried over to the current C_o, as the next
    /// selection will start from it.
    pub prior: f64,
}

/// The standing of one object class for one (action, mode).
#[derive(Debug, Clone)]
pub struct Standing {
    pub object: ClassId,
    /// o's own active model, if any (selections then use it directly).
    pub own_model: Option<i64>,
    /// Selections applied to o's P_t so far.
    pub t: u64,
    /// The paper's o*: the candidate with the highest exact mean among
    /// those reaching tau.
    pub best: Option<ClassId>,
    /// The specification heuristic (false with an own model).
    pub new_model_needed: bool,
    /// Why a new model is needed; `None` with an own model or when none is.
    pub reason: Option<SpecificationReason>,
    pub candidates: Vec<StandingCandidate>,
    /// The action's τ the standing was judged with.
    pub tau: f64,
    /// One sentence for a person: the model a selection would rely on, or
    /// why there is none yet.
    pub explanation: String,
}

/// The standing of `o` from a group snapshot.
pub fn standing(
    catalog: &Catalog,
    action: &str,
    mode: &str,
    o: ClassId,
    counts: &HashMap<(String, String), ByLineage>,
    state: Option<&SuitabilityState>,
) -> Standing {
    let t = catalog.taxonomy();
    let group = catalog.group(action, mode);
    let hyper = catalog.hyper(action);
    let tau = hyper.tau();
    let assessed = assess_in(catalog, group, &hyper, o, counts);
    let empty = SuitabilityState::default();
    let state = state.unwrap_or(&empty);
    let keys: Vec<&str> = assessed.iter().map(|a| t.iri(a.member.class)).collect();
    let priors = state.carried_over(&keys);
    let betas: Vec<BetaParams> = assessed.iter().map(|a| a.beta).collect();
    let best = best_generalising(&betas, tau);
    let own_model = group.model(o).map(|m| m.id);
    let (new_model_needed, reason) = match own_model {
        Some(_) => (false, None),
        None => {
            let s = specification(&betas, tau);
            (s.new_model_needed, s.reason)
        }
    };
    let best = best.map(|i| assessed[i].member.class);
    let explanation = explain::standing(t, o, own_model.is_some(), best, reason, &assessed, tau);
    Standing {
        object: o,
        own_model,
        t: state.t,
        best,
        new_model_needed,
        reason,
        tau,
        explanation,
        candidates: assessed
            .into_iter()
            .zip(priors)
            .map(|(assessed, prior)| StandingCandidate { assessed, prior })
            .collect(),
    }
}

/// `/v1/suitability`: the standing of one class, or of every class with
/// experience, for one (action, mode).
#[derive(Debug)]
pub struct SuitabilityView {
    pub catalog: Arc<Catalog>,
    pub action: String,
    pub mode: String,
    pub tau: f64,
    /// By object class IRI.
    pub objects: Vec<Standing>,
    /// IRIs of classes with experience that the active ontology does not
    /// contain (their experience is kept for a later ontology version).
    pub unresolved: Vec<String>,
}

/// The standing of one class for one (action, mode) with models.
#[derive(Debug)]
pub struct ActionStanding {
    pub action: String,
    pub mode: String,
    pub tau: f64,
    pub standing: Standing,
}

/// `/v1/suitability/actions`: one class for every (action, mode) with
/// models, by action and mode.
#[derive(Debug)]
pub struct EveryActionView {
    pub catalog: Arc<Catalog>,
    pub entries: Vec<ActionStanding>,
}

/// The standing of a class in the taxonomy view.
#[derive(Debug, Clone, PartialEq)]
pub enum ClassStatus {
    /// The class has its own model.
    OwnModel { model_id: i64 },
    /// A model of C_o reaches tau: the best one, with its exact mean.
    Generalised {
        model_id: i64,
        best: ClassId,
        mean: f64,
    },
    /// The specification heuristic holds.
    NewModelNeeded,
    /// Candidates with outcomes, none decisive yet.
    Undecided,
    /// No outcome of any candidate on this class.
    NoExperience,
}

/// One class of the taxonomy view.
#[derive(Debug, Clone)]
pub struct TaxonomyEntry {
    pub class: ClassId,
    /// Indexes into the view's entries.
    pub children: Vec<usize>,
    /// The class has children below the depth limit that are not included.
    pub truncated: bool,
    pub status: Option<ClassStatus>,
}

/// `/v1/taxonomy`: the hierarchy from a root, breadth first.
#[derive(Debug)]
pub struct TaxonomyView {
    pub catalog: Arc<Catalog>,
    /// The root first.
    pub entries: Vec<TaxonomyEntry>,
    /// The group the statuses are for, with its tau.
    pub group: Option<(GroupKey, f64)>,
}

/// `/v1/clusters/{class}`: C_o with each member's counts on o.
#[derive(Debug)]
pub struct ClusterView {
    pub catalog: Arc<Catalog>,
    pub object: ClassId,
    pub candidates: Vec<Assessed>,
}

/// Most buckets one histogram holds (a day of minutes is 1440).
pub const MAX_BUCKETS: i64 = 2000;
/// Buckets of a histogram when none is asked for.
pub const DEFAULT_BUCKETS: i64 = 200;

/// Outcomes read per export page: bounded memory whatever the log's size.
pub const EXPORT_PAGE: i64 = 500;

/// An export in progress: the pages of the outcome log up to the newest
/// outcome when it started. It holds no connection or transaction between
/// pages.
#[derive(Debug)]
pub struct ExportCursor {
    store: Arc<dyn Store>,
    filter: ExportFilter,
    after_id: i64,
    done: bool,
}

impl ExportCursor {
    /// The next page, oldest first; `None` after the last. The first call
    /// always answers a page, possibly empty.
    pub async fn next_page(&mut self) -> Result<Option<Vec<ExportRow>>, ServiceError> {
        if self.done {
            return Ok(None);
        }
        let rows = match self
            .store
            .export_page(self.filter.clone(), self.after_id, EXPORT_PAGE)
            .await
        {
            Ok(rows) => rows,
            Err(e) => {
                self.done = true;
                return Err(e.into());
            }
        };
        if rows.len() < EXPORT_PAGE as usize {
            self.done = true;
        }
        if let Some(last) = rows.last() {
            self.after_id = last.outcome_id;
        }
        Ok(Some(rows))
    }

    /// The id of the last outcome sent.
    pub fn after_id(&self) -> i64 {
        self.after_id
    }
}

/// The standing of `only`, or of every class with experience in the
/// snapshot (and, with `include_untried`, every class with its own model of
/// the group), for one group.
fn suitability_view(
    catalog: Arc<Catalog>,
    group: GroupKey,
    snapshot: &GroupSnapshot,
    only: Option<ClassId>,
    include_untried: bool,
) -> SuitabilityView {
    let t = catalog.taxonomy();
    let (objects, unresolved) = match only {
        Some(o) => (vec![o], Vec::new()),
        None => {
            let iris: BTreeSet<&str> = snapshot
                .counts
                .keys()
                .map(|(o, _)| o.as_str())
                .chain(snapshot.states.keys().map(String::as_str))
                .collect();
            let mut objects = BTreeSet::new();
            let mut unresolved = Vec::new();
            for iri in iris {
                match t.find(iri) {
                    Some(c) => {
                        objects.insert((t.iri(c), c));
                    }
                    None => unresolved.push(iri.to_string()),
                }
            }
            if include_untried {
                // A class with a model of its own stands without any
                // outcome: selections use that model directly.
                for c in catalog.group(&group.action, &group.mode).classes.iter() {
                    objects.insert((t.iri(c), c));
                }
            }
            (objects.into_iter().map(|(_, c)| c).collect(), unresolved)
        }
    };
    let objects = objects
        .into_iter()
        .map(|o| {
            standing(
                &catalog,
                &group.action,
                &group.mode,
                o,
                &snapshot.counts,
                snapshot.states.get(t.iri(o)),
            )
        })
        .collect();
    SuitabilityView {
        tau: catalog.hyper(&group.action).tau(),
        action: group.action,
        mode: group.mode,
        objects,
        unresolved,
        catalog,
    }
}

/// One pair's posterior as exported.
#[derive(Debug, Clone, PartialEq)]
pub struct PairPosterior {
    pub key: PairKey,
    pub counts: Counts,
    /// The posterior of the action's hyperparameters at the export's start.
    pub beta: BetaParams,
}

/// An export of the pair posteriors in progress, by key, page by page; it
/// holds no connection between pages, so a pair updated meanwhile is
/// exported as it stands when its page is read.
#[derive(Debug)]
pub struct PosteriorCursor {
    store: Arc<dyn Store>,
    catalog: Arc<Catalog>,
    filter: PairFilter,
    done: bool,
}

impl PosteriorCursor {
    /// The next page; `None` after the last. The first call always answers
    /// a page, possibly empty.
    pub async fn next_page(&mut self) -> Result<Option<Vec<PairPosterior>>, ServiceError> {
        if self.done {
            return Ok(None);
        }
        let rows = match self.store.pair_counts_page(self.filter.clone()).await {
            Ok(rows) => rows,
            Err(e) => {
                self.done = true;
                return Err(e.into());
            }
        };
        if rows.len() < EXPORT_PAGE as usize {
            self.done = true;
        }
        self.filter.after = rows.last().map(|r| r.key.clone());
        let mut hyper: Option<(String, Hyperparameters)> = None;
        let page = rows
            .into_iter()
            .map(|r| {
                let h = match &hyper {
                    Some((a, h)) if *a == r.key.action => *h,
                    _ => {
                        let h = self.catalog.hyper(&r.key.action);
                        hyper = Some((r.key.action.clone(), h));
                        h
                    }
                };
                PairPosterior {
                    beta: h.posterior(r.counts),
                    counts: r.counts,
                    key: r.key,
                }
            })
            .collect();
        Ok(Some(page))
    }
}

impl Service {
    /// Starts an export of the pair posteriors (every action and mode, or
    /// one), with the hyperparameters of the catalog at this moment.
    pub fn export_posteriors(
        &self,
        action: Option<String>,
        mode: Option<String>,
    ) -> PosteriorCursor {
        PosteriorCursor {
            store: Arc::clone(&self.store),
            catalog: self.knowledge.snapshot(),
            filter: PairFilter {
                action,
                mode,
                after: None,
                limit: EXPORT_PAGE,
            },
            done: false,
        }
    }

    /// Selections matching the filters, oldest first (newest first if the
    /// paging says so).
    pub async fn list_selections(
        &self,
        q: SelectionQuery,
        paging: Paging,
    ) -> Result<Listed<SelectionRecord>, ServiceError> {
        let catalog = self.knowledge.snapshot();
        let object_class = filter_class(&catalog, "object_class", q.object_class.as_deref())?;
        let rows = self
            .store
            .list_selections(SelectionFilter {
                action: q.action,
                mode: q.mode,
                object_class,
                robot_id: q.robot_id,
                pending: q.pending,
                after_id: paging.after_id,
                newest_first: paging.newest_first,
                limit: paging.fetch(),
            })
            .await?;
        Ok(Listed {
            catalog,
            page: paging.cut(rows, |r| r.id),
        })
    }

    /// A page of the models matching the filters, by id.
    pub async fn list_models(
        &self,
        q: ModelQuery,
        paging: Paging,
    ) -> Result<Listed<ModelRecord>, ServiceError> {
        let catalog = self.knowledge.snapshot();
        let object_class = filter_class(&catalog, "object_class", q.object_class.as_deref())?;
        let rows = self
            .store
            .list_models(&ModelFilter {
                action: q.action.as_deref(),
                mode: q.mode.as_deref(),
                object_class: object_class.as_deref(),
                include_retired: q.include_retired,
                after_id: paging.after_id,
                newest_first: paging.newest_first,
                limit: paging.fetch(),
            })
            .await?;
        Ok(Listed {
            catalog,
            page: paging.cut(rows, |m| m.id),
        })
    }

    /// One selection's response document, exactly as it was answered.
    pub async fn selection(&self, id: i64) -> Result<String, ServiceError> {
        self.store
            .get_selection(id)
            .await?
            .map(|r| r.response)
            .ok_or_else(|| ServiceError::NotFound(format!("no selection with id {id}")))
    }

    /// Outcomes matching the filters, oldest first (newest first if the
    /// paging says so).
    pub async fn list_outcomes(
        &self,
        q: OutcomeQuery,
        paging: Paging,
    ) -> Result<Listed<OutcomeRecord>, ServiceError> {
        let catalog = self.knowledge.snapshot();
        let object_class = filter_class(&catalog, "object_class", q.object_class.as_deref())?;
        let model_class = filter_class(&catalog, "model_class", q.model_class.as_deref())?;
        let rows = self
            .store
            .list_outcomes(OutcomeFilter {
                action: q.action,
                mode: q.mode,
                object_class,
                model_class,
                robot_id: q.robot_id,
                since: q.since,
                after_id: paging.after_id,
                newest_first: paging.newest_first,
                limit: paging.fetch(),
            })
            .await?;
        Ok(Listed {
            catalog,
            page: paging.cut(rows, |r| r.id),
        })
    }

    /// Outcome counts per bucket, oldest first, of the latest `limit`
    /// buckets (1 to [`MAX_BUCKETS`], default [`DEFAULT_BUCKETS`]).
    pub async fn histogram(
        &self,
        bucket: Bucket,
        action: Option<String>,
        mode: Option<String>,
        limit: Option<i64>,
    ) -> Result<Vec<BucketCounts>, ServiceError> {
        let limit = limit.unwrap_or(DEFAULT_BUCKETS);
        if !(1..=MAX_BUCKETS).contains(&limit) {
            return Err(ServiceError::Invalid(format!(
                "'limit' must be 1 to {MAX_BUCKETS}, got {limit}"
            )));
        }
        Ok(self
            .store
            .outcome_histogram(HistogramQuery {
                bucket,
                action,
                mode,
                max_buckets: limit,
            })
            .await?)
    }

    /// Every robot that asked for a selection or reported an outcome.
    /// Stored selections per action, every mode and decision.
    pub async fn selections_per_action(
        &self,
    ) -> Result<std::collections::BTreeMap<String, i64>, ServiceError> {
        Ok(self
            .store
            .selections_per_action()
            .await?
            .into_iter()
            .collect())
    }

    /// Robots by id (byte order) after the robot id a cursor named, one
    /// page of at most `limit` (1 to [`MAX_LIMIT`], default
    /// [`DEFAULT_LIMIT`]); with the robot id to continue after, when
    /// another page follows.
    pub async fn robots(
        &self,
        after_robot_id: Option<String>,
        limit: Option<i64>,
    ) -> Result<(Vec<RobotActivity>, Option<String>), ServiceError> {
        let limit = Paging::limit_of(limit)?;
        let mut rows = self
            .store
            .robot_activity(RobotPage {
                after_robot_id,
                limit: limit + 1,
            })
            .await?;
        let keep = usize::try_from(limit).unwrap_or(usize::MAX);
        let more = rows.len() > keep;
        rows.truncate(keep);
        let next = if more {
            rows.last().map(|r| r.robot_id.clone())
        } else {
            None
        };
        Ok((rows, next))
    }

    /// The standing of one class (`object_class`, IRI or unique local
    /// name), or of every class with outcomes or P_t for (action, mode);
    /// with `include_untried`, also every class with its own active model
    /// of the group and no experience yet.
    pub async fn suitability(
        &self,
        action: String,
        mode: String,
        object_class: Option<&str>,
        include_untried: bool,
    ) -> Result<SuitabilityView, ServiceError> {
        let catalog = self.knowledge.snapshot();
        require_action(&catalog, &action)?;
        require_mode(&catalog, &action, &mode)?;
        let only = object_class
            .map(|c| resolve(&catalog, "object_class", c))
            .transpose()?;
        let group = GroupKey { action, mode };
        let snapshot = self.one_snapshot(group.clone()).await?;
        Ok(suitability_view(
            catalog,
            group,
            &snapshot,
            only,
            include_untried,
        ))
    }

    /// [`Service::suitability`] for every (action, mode) with active models
    /// (of one mode if given), by action and mode, all from one snapshot of
    /// the store, so the groups agree with each other.
    pub async fn suitability_of_every_group(
        &self,
        mode: Option<String>,
        object_class: Option<&str>,
        include_untried: bool,
    ) -> Result<Vec<SuitabilityView>, ServiceError> {
        let catalog = self.knowledge.snapshot();
        if let Some(m) = &mode {
            require_mode_anywhere(&catalog, m)?;
        }
        let only = object_class
            .map(|c| resolve(&catalog, "object_class", c))
            .transpose()?;
        let mut groups: Vec<GroupKey> = catalog
            .groups()
            .filter(|(_, m, g)| !g.is_empty() && mode.as_deref().is_none_or(|x| x == *m))
            .map(|(a, m, _)| GroupKey {
                action: a.to_string(),
                mode: m.to_string(),
            })
            .collect();
        groups.sort_unstable();
        let snapshots = self.store.group_snapshots(groups.clone()).await?;
        Ok(groups
            .into_iter()
            .zip(snapshots)
            .map(|(g, s)| suitability_view(Arc::clone(&catalog), g, &s, only, include_untried))
            .collect())
    }

    /// The standing of one class for every (action, mode) with active
    /// models, all from one snapshot of the store.
    pub async fn suitability_for_every_action(
        &self,
        object_class: &str,
    ) -> Result<EveryActionView, ServiceError> {
        let catalog = self.knowledge.snapshot();
        let o = resolve(&catalog, "object_class", object_class)?;
        let mut groups: Vec<GroupKey> = catalog
            .groups()
            .filter(|(_, _, g)| !g.classes.is_empty())
            .map(|(a, m, _)| GroupKey {
                action: a.to_string(),
                mode: m.to_string(),
            })
            .collect();
        groups.sort_unstable();
        let snapshots = self.store.group_snapshots(groups.clone()).await?;
        let iri = catalog.taxonomy().iri(o);
        let entries = groups
            .into_iter()
            .zip(snapshots)
            .map(|(g, s)| ActionStanding {
                tau: catalog.hyper(&g.action).tau(),
                standing: standing(
                    &catalog,
                    &g.action,
                    &g.mode,
                    o,
                    &s.counts,
                    s.states.get(iri),
                ),
                action: g.action,
                mode: g.mode,
            })
            .collect();
        Ok(EveryActionView { catalog, entries })
    }

    /// The hierarchy from `root` (default owl:Thing) down `depth` levels,
    /// breadth first, so each class is listed once at its shortest
    /// distance from the root and the limit cuts whole levels; with a
    /// group, each class's standing for it.
    pub async fn taxonomy(
        &self,
        root: Option<&str>,
        depth: u32,
        group: Option<GroupKey>,
    ) -> Result<TaxonomyView, ServiceError> {
        let catalog = self.knowledge.snapshot();
        if let Some(g) = &group {
            require_action(&catalog, &g.action)?;
            require_mode(&catalog, &g.action, &g.mode)?;
        }
        let t = catalog.taxonomy();
        let root = match root {
            Some(r) => resolve(&catalog, "root", r)?,
            None => t.root(),
        };
        let snapshot = match &group {
            Some(g) => Some(self.one_snapshot(g.clone()).await?),
            None => None,
        };
        let mut index: HashMap<ClassId, usize> = HashMap::new();
        let mut order: Vec<(ClassId, u32)> = vec![(root, 0)];
        index.insert(root, 0);
        let mut next = 0;
        while next < order.len() {
            let (c, level) = order[next];
            next += 1;
            if level >= depth {
                continue;
            }
            for &child in t.children(c) {
                if let std::collections::hash_map::Entry::Vacant(e) = index.entry(child) {
                    e.insert(order.len());
                    order.push((child, level + 1));
                }
            }
        }
        let entries = order
            .iter()
            .map(|&(c, _)| {
                let kids = t.children(c);
                let children: Vec<usize> =
                    kids.iter().filter_map(|k| index.get(k).copied()).collect();
                TaxonomyEntry {
                    class: c,
                    truncated: children.len() < kids.len(),
                    children,
                    status: match (&group, &snapshot) {
                        (Some(g), Some(s)) => Some(class_status(&catalog, g, c, &s.counts)),
                        _ => None,
                    },
                }
            })
            .collect();
        let group = group.map(|g| {
            let tau = catalog.hyper(&g.action).tau();
            (g, tau)
        });
        Ok(TaxonomyView {
            catalog,
            entries,
            group,
        })
    }

    /// C_o of a class (IRI or unique local name) for (action, mode), each
    /// member with the counts of its model on the class.
    pub async fn cluster(
        &self,
        class: &str,
        action: String,
        mode: String,
    ) -> Result<ClusterView, ServiceError> {
        let catalog = self.knowledge.snapshot();
        require_action(&catalog, &action)?;
        require_mode(&catalog, &action, &mode)?;
        let o = resolve(&catalog, "class", class)?;
        let counts = self
            .store
            .counts_for_object(ObjectKey {
                object_class: catalog.taxonomy().iri(o).to_string(),
                action: action.clone(),
                mode: mode.clone(),
            })
            .await?;
        let group = catalog.group(&action, &mode);
        let hyper = catalog.hyper(&action);
        let candidates = assess_cluster(&catalog, group, &hyper, o, |m, lineage| {
            counts
                .get(m)
                .map_or_else(Counts::default, |p| p.of(lineage))
        });
        Ok(ClusterView {
            catalog,
            object: o,
            candidates,
        })
    }

    /// Starts an export of the outcome log, optionally of one action and
    /// mode. Its end is fixed now, which makes the export a snapshot of the
    /// append-only log and surfaces a database failure before anything is
    /// sent.
    pub async fn export(
        &self,
        action: Option<String>,
        mode: Option<String>,
    ) -> Result<ExportCursor, ServiceError> {
        let up_to_id = self.store.last_outcome_id().await?;
        Ok(ExportCursor {
            store: Arc::clone(&self.store),
            filter: ExportFilter {
                action,
                mode,
                up_to_id,
            },
            after_id: 0,
            done: false,
        })
    }

    async fn one_snapshot(&self, group: GroupKey) -> Result<GroupSnapshot, ServiceError> {
        self.store
            .group_snapshots(vec![group])
            .await?
            .pop()
            .ok_or_else(|| ServiceError::Internal("the store answered no snapshot".into()))
    }
}

fn class_status(
    catalog: &Catalog,
    g: &GroupKey,
    o: ClassId,
    counts: &HashMap<(String, String), ByLineage>,
) -> ClassStatus {
    let group = catalog.group(&g.action, &g.mode);
    if let Some(own) = group.model(o) {
        return ClassStatus::OwnModel { model_id: own.id };
    }
    let hyper = catalog.hyper(&g.action);
    let tau = hyper.tau();
    let assessed = assess_in(catalog, group, &hyper, o, counts);
    let betas: Vec<BetaParams> = assessed.iter().map(|a| a.beta).collect();
    if let Some(i) = best_generalising(&betas, tau) {
        return ClassStatus::Generalised {
            model_id: assessed[i].model_id,
            best: assessed[i].member.class,
            mean: betas[i].mean(),
        };
    }
    if specification(&betas, tau).new_model_needed {
        ClassStatus::NewModelNeeded
    } else if assessed
        .iter()
        .any(|a| a.counts.successes + a.counts.failures > 0)
    {
        ClassStatus::Undecided
    } else {
        ClassStatus::NoExperience
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paging_checks_the_limit_and_cuts_one_past_the_page() {
        assert_eq!(Paging::new(None, 0).map(|p| p.limit()).ok(), Some(100));
        assert_eq!(
            Paging::new(Some(1000), 5).map(|p| p.after_id()).ok(),
            Some(5)
        );
        for bad in [0, -1, 1001] {
            match Paging::new(Some(bad), 0) {
                Err(ServiceError::Malformed(m)) => {
                    assert!(m.contains(&format!("got {bad}")), "{m}")
                }
                other => panic!("{bad}: {other:?}"),
            }
        }
        let p = Paging::new(Some(2), 0).ok().unwrap_or(Paging {
            after_id: 0,
            limit: 2,
            newest_first: false,
        });
        assert_eq!(p.fetch(), 3);
        let full = p.cut(vec![4, 7, 9], |&x| x);
        assert_eq!((full.items, full.next_after), (vec![4, 7], Some(7)));
        let last = p.cut(vec![4, 7], |&x| x);
        assert_eq!((last.items, last.next_after), (vec![4, 7], None));
    }
}

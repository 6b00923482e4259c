//! The class hierarchy as a DAG rooted at `owl:Thing`, with everything a
//! cluster or similarity query needs computed once at build time.
//!
//! Per class we keep its parents, children, depth (longest path from the
//! root, root = 1) and its ancestor list (itself included) sorted by id, each
//! ancestor with the shortest upward distance to it. LCS is then a merge of
//! two short sorted lists and a cluster query touches only the classes it
//! returns, so neither needs a graph search.

use std::collections::hash_map::Entry;
use std::sync::Arc;

/// Class IRIs are hashed millions of times while a large ontology loads;
/// foldhash is several times faster than SipHash and still seeded per process.
type HashMap<K, V> = std::collections::HashMap<K, V, foldhash::fast::RandomState>;

fn map<K, V>(capacity: usize) -> HashMap<K, V> {
    HashMap::with_capacity_and_hasher(capacity, foldhash::fast::RandomState::default())
}

use super::suggest::{MAX_SUGGEST_REFERENCE, NameIndex};
use super::{LookupError, OWL_THING, OntologyError, excerpt, local_name};

/// Index of a class in its [`Taxonomy`]. Only meaningful for the taxonomy
/// that produced it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ClassId(u32);

impl ClassId {
    /// The position of the class in [`Taxonomy::classes`].
    pub fn index(self) -> usize {
        self.0 as usize
    }

    pub(super) fn new(i: usize) -> Self {
        // Class counts are bounded by `Limits::max_classes`, far below u32::MAX.
        Self(i as u32)
    }
}

/// How a cluster member is related to the object class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Relation {
    Ancestor,
    Sibling,
    Child,
}

impl Relation {
    pub fn as_str(self) -> &'static str {
        match self {
            Relation::Ancestor => "ancestor",
            Relation::Sibling => "sibling",
            Relation::Child => "child",
        }
    }
}

/// One member of an object cluster C_o.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterMember {
    pub class: ClassId,
    pub relation: Relation,
    /// Wu-Palmer similarity s(o, member).
    pub similarity: f64,
}

/// Wu-Palmer similarity with the quantities it was computed from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    pub similarity: f64,
    pub lcs: ClassId,
    pub depth_a: u32,
    pub depth_b: u32,
    pub depth_lcs: u32,
}

/// Summary figures of a taxonomy, for upload responses and logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaxonomyStats {
    /// Classes, `owl:Thing` included.
    pub classes: usize,
    /// Named `rdfs:subClassOf` edges kept (implicit edges to `owl:Thing` excluded).
    pub subclass_edges: usize,
    pub max_depth: u32,
    /// Classes with more than one named parent.
    pub multi_parent_classes: usize,
}

/// A set of classes (for example those with an execution model for one
/// action and mode), cheap to test and to iterate.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ClassSet {
    sorted: Vec<ClassId>,
}

impl ClassSet {
    pub fn new(classes: impl IntoIterator<Item = ClassId>) -> Self {
        let mut sorted: Vec<ClassId> = classes.into_iter().collect();
        sorted.sort_unstable();
        sorted.dedup();
        Self { sorted }
    }

    pub fn contains(&self, c: ClassId) -> bool {
        self.sorted.binary_search(&c).is_ok()
    }

    /// Adds `c`; O(len) for the shift, independent of the taxonomy's size.
    pub fn insert(&mut self, c: ClassId) {
        if let Err(at) = self.sorted.binary_search(&c) {
            self.sorted.insert(at, c);
        }
    }

    /// Removes `c` if present.
    pub fn remove(&mut self, c: ClassId) {
        if let Ok(at) = self.sorted.binary_search(&c) {
            self.sorted.remove(at);
        }
    }

    pub fn len(&self) -> usize {
        self.sorted.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sorted.is_empty()
    }

    pub fn iter(&self) -> impl Iterator<Item = ClassId> + '_ {
        self.sorted.iter().copied()
    }
}

#[derive(Debug, Clone)]
enum NameEntry {
    Unique(ClassId),
    Ambiguous(Vec<ClassId>),
}

/// Collects classes, labels and subclass edges; [`TaxonomyBuilder::build`]
/// checks them and pre-computes the query structures.
#[derive(Debug, Default)]
pub struct TaxonomyBuilder {
    /// Each IRI is allocated once and shared by `ids` and `iris`.
    ids: HashMap<Arc<str>, u32>,
    iris: Vec<Arc<str>>,
    /// Labels seen for any IRI (properties too); only classes keep theirs.
    labels: HashMap<Box<str>, (LabelRank, Box<str>)>,
    edges: Vec<(u32, u32)>,
    self_loops: Vec<u32>,
}

/// Which label to prefer when a class has several: no language tag or
/// English first, then any other language; among equals the first seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum LabelRank {
    Plain,
    English,
    Other,
}

impl TaxonomyBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    fn intern(&mut self, iri: &str) -> u32 {
        if let Some(&id) = self.ids.get(iri) {
            return id;
        }
        let id = self.iris.len() as u32;
        let shared: Arc<str> = Arc::from(iri);
        self.iris.push(Arc::clone(&shared));
        self.ids.insert(shared, id);
        id
    }

    /// Declares `iri` a class (typed `owl:Class` or `rdfs:Class`).
    pub fn declare_class(&mut self, iri: &str) {
        self.intern(iri);
    }

    /// Records `child rdfs:subClassOf parent`; both become classes.
    /// A class declared its own superclass is ignored with a warning.
    pub fn add_subclass(&mut self, child: &str, parent: &str) {
        let c = self.intern(child);
        let p = self.intern(parent);
        if c == p {
            self.self_loops.push(c);
        } else {
            self.edges.push((c, p));
        }
    }

    /// Records an `rdfs:label` for any IRI; it is kept if the IRI is a class.
    pub fn set_label(&mut self, iri: &str, label: &str, language: Option<&str>) {
        let rank = match language {
            None | Some("") => LabelRank::Plain,
            Some(l)
                if l.eq_ignore_ascii_case("en") || l.to_ascii_lowercase().starts_with("en-") =>
            {
                LabelRank::English
            }
            Some(_) => LabelRank::Other,
        };
        // Look up before inserting so a repeated label allocates nothing.
        if let Some(current) = self.labels.get_mut(iri) {
            if rank < current.0 {
                *current = (rank, label.into());
            }
        } else {
            self.labels.insert(iri.into(), (rank, label.into()));
        }
    }

    /// Number of classes declared so far (`owl:Thing` not counted unless named).
    pub fn class_count(&self) -> usize {
        self.iris.len()
    }

    /// [`TaxonomyBuilder::build_within`] with the default ancestor budget.
    pub fn build(self) -> Result<(Taxonomy, Vec<String>), OntologyError> {
        self.build_within(DEFAULT_MAX_ANCESTOR_ENTRIES)
    }

    /// Checks the hierarchy and pre-computes depths, ancestor lists and the
    /// name index. Returns the taxonomy and warnings about what was ignored.
    ///
    /// The ancestor lists together may hold at most `max_ancestor_entries`
    /// entries (8 bytes each): they grow with classes × depth, so a long
    /// chain would otherwise exhaust memory. The count is exact and kept
    /// while building, and the build stops before storing one entry more.
    pub fn build_within(
        mut self,
        max_ancestor_entries: usize,
    ) -> Result<(Taxonomy, Vec<String>), OntologyError> {
        if self.iris.is_empty() {
            return Err(OntologyError::NoClasses);
        }
        let mut warnings = Vec::new();
        for &c in &self.self_loops {
            warnings.push(format!(
                "ignored '{} rdfs:subClassOf {}': a class is always its own subclass",
                self.iris[c as usize], self.iris[c as usize]
            ));
        }
        let root = self.intern(OWL_THING) as usize;
        let n = self.iris.len();

        self.edges.sort_unstable();
        self.edges.dedup();
        let mut parents: Vec<Vec<ClassId>> = vec![Vec::new(); n];
        for &(c, p) in &self.edges {
            parents[c as usize].push(ClassId(p));
        }
        let subclass_edges = self
            .edges
            .iter()
            .filter(|&&(_, p)| p as usize != root)
            .count();
        let multi_parent_classes = parents
            .iter()
            .filter(|ps| ps.iter().filter(|p| p.index() != root).count() > 1)
            .count();
        for (i, ps) in parents.iter_mut().enumerate() {
            if ps.is_empty() && i != root {
                ps.push(ClassId::new(root));
            }
        }
        let mut children: Vec<Vec<ClassId>> = vec![Vec::new(); n];
        for (i, ps) in parents.iter().enumerate() {
            for p in ps {
                children[p.index()].push(ClassId::new(i));
            }
        }

        let order = topological_order(&parents, &children, root, &self.iris)?;

        let (depth, anc_span, ancestors) =
            ancestor_lists(&parents, &order, &self.iris, max_ancestor_entries)?;

        let mut labels: Vec<Option<Box<str>>> = vec![None; n];
        for (iri, (_, label)) in self.labels.drain() {
            if let Some(&id) = self.ids.get(&*iri) {
                labels[id as usize] = Some(label);
            }
        }

        let mut names: HashMap<Box<str>, NameEntry> = map(n);
        for (i, iri) in self.iris.iter().enumerate() {
            let id = ClassId::new(i);
            let name = local_name(iri);
            if name == &**iri {
                continue;
            }
            match names.entry(name.into()) {
                Entry::Vacant(e) => {
                    e.insert(NameEntry::Unique(id));
                }
                Entry::Occupied(mut e) => match e.get_mut() {
                    NameEntry::Unique(first) => {
                        let first = *first;
                        e.insert(NameEntry::Ambiguous(vec![first, id]));
                    }
                    NameEntry::Ambiguous(ids) => ids.push(id),
                },
            }
        }
        let iris = &self.iris;
        let suggestions = NameIndex::new(
            names.iter().map(|(name, entry)| {
                let id = match entry {
                    NameEntry::Unique(id) => *id,
                    NameEntry::Ambiguous(ids) => ids.first().copied().unwrap_or(ClassId(0)),
                };
                (&**name, id)
            }),
            |c| local_name(&iris[c.index()]),
        );

        for ps in &mut parents {
            ps.sort_unstable();
        }
        for cs in &mut children {
            cs.sort_unstable();
        }
        let max_depth = depth.iter().copied().max().unwrap_or(1);
        let stats = TaxonomyStats {
            classes: n,
            subclass_edges,
            max_depth,
            multi_parent_classes,
        };
        let taxonomy = Taxonomy {
            root: ClassId::new(root),
            iris: self.iris,
            labels,
            ids: self.ids,
            suggestions,
            names,
            parents,
            children,
            depth,
            anc_span,
            ancestors,
            stats,
        };
        Ok((taxonomy, warnings))
    }
}

/// Default of [`TaxonomyBuilder::build_within`]'s budget: 32 million
/// entries, 256 MiB of ancestor lists. A balanced million-class tree needs
/// about 8 million; a plain chain of 8,000 classes needs 32 million.
pub const DEFAULT_MAX_ANCESTOR_ENTRIES: usize = 32_000_000;

/// Depths (longest path from the root) and ancestor lists (shortest upward
/// distance per ancestor, sorted by id), both computed from the parents'
/// values while visiting classes parents-first.
///
/// A class's list is the union of its parents' lists, deduplicated with a
/// per-class stamp instead of sort-and-dedup, so the scratch list never
/// holds more than the class's real ancestors and the running total is
/// exact: a DAG whose paths multiply (a ladder of classes with two parents
/// each) is charged for its distinct ancestors, not for its paths.
#[allow(clippy::type_complexity)]
fn ancestor_lists(
    parents: &[Vec<ClassId>],
    order: &[ClassId],
    iris: &[Arc<str>],
    max_entries: usize,
) -> Result<(Vec<u32>, Vec<(u32, u32)>, Vec<(ClassId, u32)>), OntologyError> {
    let n = parents.len();
    // Spans are u32 offsets; the budget keeps the total below that.
    let limit = max_entries.min(u32::MAX as usize);
    let mut depth = vec![0u32; n];
    let mut span = vec![(0u32, 0u32); n];
    let mut anc: Vec<(ClassId, u32)> = Vec::new();
    // seen[a] == c marks `a` as already in class c's scratch list, at slot[a].
    let mut seen = vec![u32::MAX; n];
    let mut slot = vec![0u32; n];
    let mut scratch: Vec<(ClassId, u32)> = Vec::new();
    for (done, &c) in order.iter().enumerate() {
        let ci = c.index();
        let over = |stored: usize| OntologyError::TooManyAncestorEntries {
            limit: max_entries,
            stored,
            classes_done: done,
            classes: n,
            class: iris[ci].to_string(),
        };
        if anc.len() >= limit {
            return Err(over(anc.len()));
        }
        let stamp = c.0;
        scratch.clear();
        scratch.push((c, 0));
        seen[ci] = stamp;
        slot[ci] = 0;
        let mut d = 0;
        if let [p] = parents[ci][..] {
            // One parent (trees, chains): its list shifted by one, plus `c`.
            // `c` is not among its parent's ancestors, so nothing to dedup.
            let (s, e) = span[p.index()];
            if anc.len() + 1 + (e - s) as usize > limit {
                return Err(over(anc.len()));
            }
            d = depth[p.index()];
            scratch.extend(
                anc[s as usize..e as usize]
                    .iter()
                    .map(|&(a, dist)| (a, dist + 1)),
            );
        }
        for p in parents[ci].iter().filter(|_| parents[ci].len() > 1) {
            d = d.max(depth[p.index()]);
            let (s, e) = span[p.index()];
            for &(a, dist) in &anc[s as usize..e as usize] {
                let ai = a.index();
                if seen[ai] == stamp {
                    let k = slot[ai] as usize;
                    scratch[k].1 = scratch[k].1.min(dist + 1);
                } else {
                    if anc.len() + scratch.len() >= limit {
                        return Err(over(anc.len()));
                    }
                    seen[ai] = stamp;
                    slot[ai] = scratch.len() as u32;
                    scratch.push((a, dist + 1));
                }
            }
        }
        depth[ci] = d + 1;
        scratch.sort_unstable_by_key(|x| x.0);
        let needed = anc.len() + scratch.len();
        if needed > anc.capacity() {
            // Grow by doubling but never past the budget, so the peak while
            // reallocating stays near 1.5 times the budget, not 3 times.
            let target = needed.max(anc.capacity() * 2).min(limit).max(needed);
            // A budget set higher than the machine can hold must still not
            // abort the process: a failed allocation is an error like any other.
            if anc.try_reserve_exact(target - anc.len()).is_err() {
                return Err(OntologyError::OutOfMemory {
                    bytes: target.saturating_mul(std::mem::size_of::<(ClassId, u32)>()),
                    entries: anc.len(),
                    class: iris[ci].to_string(),
                });
            }
        }
        let s = anc.len() as u32;
        anc.extend_from_slice(&scratch);
        span[ci] = (s, anc.len() as u32);
    }
    anc.shrink_to_fit();
    Ok((depth, span, anc))
}

/// Kahn's algorithm from the root. A class left unordered still has an
/// unordered parent, so walking up through unordered parents must repeat a
/// class: that closes the cycle named in the error.
fn topological_order(
    parents: &[Vec<ClassId>],
    children: &[Vec<ClassId>],
    root: usize,
    iris: &[Arc<str>],
) -> Result<Vec<ClassId>, OntologyError> {
    let n = parents.len();
    let mut pending: Vec<usize> = parents.iter().map(Vec::len).collect();
    let mut order = Vec::with_capacity(n);
    if pending[root] == 0 {
        order.push(ClassId::new(root));
    }
    let mut next = 0;
    while next < order.len() {
        let c: ClassId = order[next];
        next += 1;
        for &child in &children[c.index()] {
            let d = &mut pending[child.index()];
            *d -= 1;
            if *d == 0 {
                order.push(child);
            }
        }
    }
    if order.len() == n {
        return Ok(order);
    }
    let mut c = (0..n).find(|&i| pending[i] > 0).unwrap_or(root);
    let mut position: HashMap<usize, usize> = map(0);
    let mut path: Vec<usize> = Vec::new();
    while let Entry::Vacant(e) = position.entry(c) {
        e.insert(path.len());
        path.push(c);
        match parents[c].iter().find(|p| pending[p.index()] > 0) {
            Some(p) => c = p.index(),
            None => break,
        }
    }
    let from = position.get(&c).copied().unwrap_or(0);
    let mut classes: Vec<String> = path[from..].iter().map(|&i| iris[i].to_string()).collect();
    classes.push(iris[c].to_string());
    Err(OntologyError::Cycle { classes })
}

/// A class hierarchy rooted at `owl:Thing`, immutable once built.
#[derive(Debug, Clone)]
pub struct Taxonomy {
    root: ClassId,
    iris: Vec<Arc<str>>,
    labels: Vec<Option<Box<str>>>,
    ids: HashMap<Arc<str>, u32>,
    names: HashMap<Box<str>, NameEntry>,
    suggestions: NameIndex,
    parents: Vec<Vec<ClassId>>,
    children: Vec<Vec<ClassId>>,
    depth: Vec<u32>,
    /// `ancestors[s..e]` is a class's ancestor list; lists are stored in
    /// topological order, so the spans are not sorted by class id.
    anc_span: Vec<(u32, u32)>,
    ancestors: Vec<(ClassId, u32)>,
    stats: TaxonomyStats,
}

impl Taxonomy {
    /// Number of classes, `owl:Thing` included.
    pub fn len(&self) -> usize {
        self.iris.len()
    }

    /// Never true: a built taxonomy has at least `owl:Thing` and one class.
    pub fn is_empty(&self) -> bool {
        self.iris.is_empty()
    }

    pub fn stats(&self) -> TaxonomyStats {
        self.stats
    }

    /// `owl:Thing`.
    pub fn root(&self) -> ClassId {
        self.root
    }

    /// All classes in id order.
    pub fn classes(&self) -> impl ExactSizeIterator<Item = ClassId> + '_ {
        (0..self.iris.len()).map(ClassId::new)
    }

    pub fn iri(&self, c: ClassId) -> &str {
        &self.iris[c.index()]
    }

    /// The local name (after `#` or the last `/`), or the IRI when it has none.
    pub fn name(&self, c: ClassId) -> &str {
        local_name(self.iri(c))
    }

    pub fn label(&self, c: ClassId) -> Option<&str> {
        self.labels[c.index()].as_deref()
    }

    /// Longest path length from `owl:Thing`, which has depth 1.
    pub fn depth(&self, c: ClassId) -> u32 {
        self.depth[c.index()]
    }

    /// Direct parents, sorted by id; `owl:Thing` for a class with no named superclass.
    pub fn parents(&self, c: ClassId) -> &[ClassId] {
        &self.parents[c.index()]
    }

    /// Direct children, sorted by id.
    pub fn children(&self, c: ClassId) -> &[ClassId] {
        &self.children[c.index()]
    }

    /// Every ancestor of `c`, `c` itself included (distance 0), sorted by id,
    /// each with the shortest upward path length to it.
    pub fn ancestors(&self, c: ClassId) -> &[(ClassId, u32)] {
        let (s, e) = self.anc_span[c.index()];
        &self.ancestors[s as usize..e as usize]
    }

    /// Whether `a` is an ancestor of `c` (every class is its own ancestor).
    pub fn is_ancestor(&self, a: ClassId, c: ClassId) -> bool {
        self.ancestors(c)
            .binary_search_by_key(&a, |&(x, _)| x)
            .is_ok()
    }

    /// The class with exactly this IRI, if any; no suggestions computed.
    pub fn find(&self, iri: &str) -> Option<ClassId> {
        self.ids.get(iri).map(|&id| ClassId(id))
    }

    /// Resolves a class by full IRI or by unique local name. The name an
    /// error echoes is cut to 200 characters.
    pub fn lookup(&self, reference: &str) -> Result<ClassId, LookupError> {
        if let Some(id) = self.find(reference) {
            return Ok(id);
        }
        match self.names.get(reference) {
            Some(NameEntry::Unique(id)) => Ok(*id),
            Some(NameEntry::Ambiguous(ids)) => {
                let mut iris: Vec<String> = ids.iter().map(|&c| self.iri(c).to_string()).collect();
                iris.sort();
                Err(LookupError::Ambiguous {
                    name: excerpt(reference),
                    iris,
                })
            }
            None => Err(LookupError::Unknown {
                name: excerpt(reference),
                suggestions: self.suggest(reference, 3),
            }),
        }
    }

    /// Up to `max` local names close to `reference`'s local name: within
    /// two edits, case-insensitively, closest first; then names it is a
    /// case-insensitive prefix of (3 bytes or more). Ties go by
    /// case-insensitive name, then name. A local name longer than
    /// 1024 bytes gets none. Served from an index built at load time, so the
    /// cost does not grow with the number of classes.
    pub fn suggest(&self, reference: &str, max: usize) -> Vec<String> {
        let name = local_name(reference);
        if name.len() > MAX_SUGGEST_REFERENCE {
            return Vec::new();
        }
        self.suggestions
            .suggest(&name.to_lowercase(), max)
            .into_iter()
            .map(|c| self.name(c).to_string())
            .collect()
    }

    /// Least common subsumer: the deepest common ancestor of `a` and `b`
    /// (each class is its own ancestor), ties broken by the smaller IRI.
    pub fn lcs(&self, a: ClassId, b: ClassId) -> ClassId {
        self.lcs_with_distances(a, b).0
    }

    /// LCS with the shortest upward distances from `a` and from `b` to it.
    fn lcs_with_distances(&self, a: ClassId, b: ClassId) -> (ClassId, u32, u32) {
        let (xa, xb) = (self.ancestors(a), self.ancestors(b));
        let (mut i, mut j) = (0, 0);
        let mut best: Option<(ClassId, u32, u32)> = None;
        while i < xa.len() && j < xb.len() {
            let (ca, da) = xa[i];
            let (cb, db) = xb[j];
            if ca < cb {
                i += 1;
            } else if cb < ca {
                j += 1;
            } else {
                let better = match best {
                    None => true,
                    Some((cur, _, _)) => {
                        let (dn, dc) = (self.depth(ca), self.depth(cur));
                        dn > dc || (dn == dc && self.iri(ca) < self.iri(cur))
                    }
                };
                if better {
                    best = Some((ca, da, db));
                }
                i += 1;
                j += 1;
            }
        }
        // Both lists contain the root, so a common ancestor always exists.
        best.unwrap_or((self.root, self.depth(a) - 1, self.depth(b) - 1))
    }

    /// Wu-Palmer similarity s(a, b) = 2D / ((D + dist(a, L)) + (D + dist(b, L)))
    /// with L = LCS(a, b) and D = depth(L); s(a, a) = 1. On a tree this is
    /// the paper's 2·depth(LCS) / (depth(a) + depth(b)).
    pub fn similarity(&self, a: ClassId, b: ClassId) -> f64 {
        self.similarity_detail(a, b).similarity
    }

    pub fn similarity_detail(&self, a: ClassId, b: ClassId) -> Similarity {
        let (lcs, da, db) = self.lcs_with_distances(a, b);
        let d = self.depth(lcs);
        let similarity = if a == b {
            1.0
        } else {
            2.0 * f64::from(d) / f64::from(2 * d + da + db)
        };
        Similarity {
            similarity,
            lcs,
            depth_a: self.depth(a),
            depth_b: self.depth(b),
            depth_lcs: d,
        }
    }

    /// How `m` relates to `o` in the cluster sense, if at all: ancestor,
    /// else sibling (shares a direct parent), else direct child.
    pub fn relation(&self, o: ClassId, m: ClassId) -> Option<Relation> {
        if m == o {
            return None;
        }
        if self.is_ancestor(m, o) {
            return Some(Relation::Ancestor);
        }
        let (po, pm) = (self.parents(o), self.parents(m));
        if po.iter().any(|p| pm.binary_search(p).is_ok()) {
            return Some(Relation::Sibling);
        }
        if pm.binary_search(&o).is_ok() {
            return Some(Relation::Child);
        }
        None
    }

    /// Siblings of `o`: the other children of any of its direct parents, sorted by id.
    pub fn siblings(&self, o: ClassId) -> Vec<ClassId> {
        let mut out: Vec<ClassId> = self
            .parents(o)
            .iter()
            .flat_map(|&p| self.children(p).iter().copied())
            .filter(|&c| c != o)
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The object cluster C_o (paper, Definition 1): ancestors, siblings and
    /// direct children of `o` that are in `with_model`, `o` excluded, each
    /// with its relation and s(o, member). Sorted by relation, then by
    /// decreasing similarity, then by IRI.
    pub fn cluster(&self, o: ClassId, with_model: &ClassSet) -> Vec<ClusterMember> {
        let mut out = Vec::new();
        self.cluster_into(o, with_model, &mut out);
        out
    }

    /// [`Taxonomy::cluster`] into a caller-owned buffer, for hot paths that
    /// reuse it.
    pub fn cluster_into(&self, o: ClassId, with_model: &ClassSet, out: &mut Vec<ClusterMember>) {
        out.clear();
        let member = |c: ClassId, relation: Relation| ClusterMember {
            class: c,
            relation,
            similarity: self.similarity(o, c),
        };
        let structural = self.ancestors(o).len()
            + self.children(o).len()
            + self
                .parents(o)
                .iter()
                .map(|&p| self.children(p).len())
                .sum::<usize>();
        if with_model.len() <= structural {
            // Few models: classify each one (a few binary searches apiece).
            for m in with_model.iter() {
                if let Some(r) = self.relation(o, m) {
                    out.push(member(m, r));
                }
            }
        } else {
            // Many models: walk the structure around `o` and keep modelled classes.
            for &(a, _) in self.ancestors(o) {
                if a != o && with_model.contains(a) {
                    out.push(member(a, Relation::Ancestor));
                }
            }
            for &p in self.parents(o) {
                for &s in self.children(p) {
                    if s != o && with_model.contains(s) && !out.iter().any(|m| m.class == s) {
                        out.push(member(s, Relation::Sibling));
                    }
                }
            }
            for &c in self.children(o) {
                if with_model.contains(c) && !out.iter().any(|m| m.class == c) {
                    out.push(member(c, Relation::Child));
                }
            }
        }
        out.sort_by(|x, y| {
            x.relation
                .cmp(&y.relation)
                .then(y.similarity.total_cmp(&x.similarity))
                .then_with(|| self.iri(x.class).cmp(self.iri(y.class)))
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EX: &str = "http://example.org/o#";

    fn iri(name: &str) -> String {
        format!("{EX}{name}")
    }

    fn build(edges: &[(&str, &str)], extra: &[&str]) -> Taxonomy {
        let mut b = TaxonomyBuilder::new();
        for c in extra {
            b.declare_class(&iri(c));
        }
        for (c, p) in edges {
            b.add_subclass(&iri(c), &iri(p));
        }
        b.build().expect("valid taxonomy").0
    }

    fn id(t: &Taxonomy, name: &str) -> ClassId {
        t.lookup(name).expect("known class")
    }

    /// The fruit/container part of the paper's household hierarchy.
    fn household() -> Taxonomy {
        build(
            &[
                ("Food", "Object"),
                ("Fruit", "Food"),
                ("Apple", "Fruit"),
                ("Banana", "Fruit"),
                ("Orange", "Fruit"),
                ("FoodContainer", "Object"),
                ("SugarBox", "FoodContainer"),
                ("ChipsCan", "FoodContainer"),
                ("TomatoCan", "FoodContainer"),
                ("GrannySmith", "Apple"),
            ],
            &[],
        )
    }

    #[test]
    fn depths_on_a_tree() {
        let t = household();
        assert_eq!(t.depth(t.root()), 1);
        assert_eq!(t.depth(id(&t, "Object")), 2);
        assert_eq!(t.depth(id(&t, "Apple")), 5);
        assert_eq!(t.depth(id(&t, "GrannySmith")), 6);
        assert_eq!(t.depth(id(&t, "SugarBox")), 4);
        assert_eq!(t.stats().max_depth, 6);
        assert_eq!(t.stats().subclass_edges, 10);
        assert_eq!(t.stats().multi_parent_classes, 0);
    }

    #[test]
    fn wu_palmer_matches_the_paper_formula_on_a_tree() {
        let t = household();
        let (apple, orange) = (id(&t, "Apple"), id(&t, "Orange"));
        // LCS = Fruit (depth 4): 2*4 / (5 + 5)
        assert_eq!(t.lcs(apple, orange), id(&t, "Fruit"));
        assert!((t.similarity(apple, orange) - 0.8).abs() < 1e-12);
        // Apple vs SugarBox: LCS Object (2): 2*2/(5+4)
        assert!((t.similarity(apple, id(&t, "SugarBox")) - 4.0 / 9.0).abs() < 1e-12);
        // Ancestor: Apple vs Fruit: LCS Fruit: 2*4/(5+4)
        assert!((t.similarity(apple, id(&t, "Fruit")) - 8.0 / 9.0).abs() < 1e-12);
        assert_eq!(t.similarity(apple, apple), 1.0);
        let d = t.similarity_detail(apple, orange);
        assert_eq!((d.depth_a, d.depth_b, d.depth_lcs), (5, 5, 4));
        assert_eq!(t.similarity(apple, orange), t.similarity(orange, apple));
    }

    #[test]
    fn dag_depth_is_longest_path_and_similarity_uses_shortest_distances() {
        // Thing > A > B > C; Thing > D; X has parents C and D.
        let t = build(
            &[("B", "A"), ("C", "B"), ("X", "C"), ("X", "D")],
            &["A", "D"],
        );
        let x = id(&t, "X");
        assert_eq!(t.depth(x), 5);
        assert_eq!(t.parents(x).len(), 2);
        assert_eq!(t.stats().multi_parent_classes, 1);
        // s(X, D): LCS = D (depth 2), dist(X,D) = 1, dist(D,D) = 0 -> 4/(3+2)
        let d = id(&t, "D");
        assert_eq!(t.lcs(x, d), d);
        assert!((t.similarity(x, d) - 4.0 / 5.0).abs() < 1e-12);
        // ancestor distances: X->A is 3 (via C, B)
        let a = id(&t, "A");
        let dist = t.ancestors(x).iter().find(|(c, _)| *c == a).map(|x| x.1);
        assert_eq!(dist, Some(3));
    }

    #[test]
    fn lcs_ties_break_by_smaller_iri() {
        // X and Y both under P and Q (same depth): LCS is the smaller IRI, P.
        let t = build(&[("X", "Q"), ("X", "P"), ("Y", "P"), ("Y", "Q")], &[]);
        assert_eq!(t.lcs(id(&t, "X"), id(&t, "Y")), id(&t, "P"));
    }

    #[test]
    fn cluster_relations_and_model_filter() {
        let t = household();
        let models = ClassSet::new(
            ["Apple", "Food", "Orange", "GrannySmith", "SugarBox"].map(|n| id(&t, n)),
        );
        let c = t.cluster(id(&t, "Apple"), &models);
        let got: Vec<(&str, Relation)> = c.iter().map(|m| (t.name(m.class), m.relation)).collect();
        assert_eq!(
            got,
            vec![
                ("Food", Relation::Ancestor),
                ("Orange", Relation::Sibling),
                ("GrannySmith", Relation::Child),
            ]
        );
        // o itself is never in its cluster, unrelated classes never are.
        let banana = t.cluster(id(&t, "Banana"), &models);
        let names: Vec<&str> = banana.iter().map(|m| t.name(m.class)).collect();
        assert_eq!(names, vec!["Food", "Apple", "Orange"]);
    }

    #[test]
    fn cluster_strategies_agree() {
        // Many models (every class) takes the structural walk; compare it
        // with the per-model classification on each class.
        let t = household();
        let all = ClassSet::new(t.classes());
        for o in t.classes() {
            let walked = t.cluster(o, &all);
            let mut classified: Vec<ClusterMember> = t
                .classes()
                .filter_map(|m| {
                    t.relation(o, m).map(|relation| ClusterMember {
                        class: m,
                        relation,
                        similarity: t.similarity(o, m),
                    })
                })
                .collect();
            classified.sort_by(|x, y| {
                x.relation
                    .cmp(&y.relation)
                    .then(y.similarity.total_cmp(&x.similarity))
                    .then_with(|| t.iri(x.class).cmp(t.iri(y.class)))
            });
            assert_eq!(walked, classified, "cluster of {}", t.name(o));
        }
    }

    #[test]
    fn ancestor_relation_wins_over_sibling_in_a_dag() {
        // O has parents P and Q, and Q is also a child of P: Q is both a
        // parent (ancestor) and a sibling of O; ancestor comes first.
        let t = build(&[("Q", "P"), ("O", "P"), ("O", "Q")], &[]);
        let models = ClassSet::new([id(&t, "Q")]);
        let c = t.cluster(id(&t, "O"), &models);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].relation, Relation::Ancestor);
    }

    #[test]
    fn top_level_classes_are_children_of_thing() {
        let t = build(&[], &["A", "B"]);
        let (a, b) = (id(&t, "A"), id(&t, "B"));
        assert_eq!(t.parents(a), &[t.root()]);
        assert_eq!(t.siblings(a), vec![b]);
        assert_eq!(t.lcs(a, b), t.root());
        assert!((t.similarity(a, b) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn cycles_are_named() {
        let mut b = TaxonomyBuilder::new();
        b.add_subclass(&iri("A"), &iri("B"));
        b.add_subclass(&iri("B"), &iri("C"));
        b.add_subclass(&iri("C"), &iri("A"));
        b.add_subclass(&iri("D"), &iri("A"));
        match b.build() {
            Err(OntologyError::Cycle { classes }) => {
                assert_eq!(classes.len(), 4, "{classes:?}");
                assert_eq!(classes.first(), classes.last());
                for n in ["A", "B", "C"] {
                    assert!(classes.contains(&iri(n)), "{classes:?}");
                }
            }
            other => panic!("expected a cycle, got {other:?}"),
        }
    }

    #[test]
    fn self_loops_are_ignored_with_a_warning() {
        let mut b = TaxonomyBuilder::new();
        b.add_subclass(&iri("A"), &iri("A"));
        let (t, warnings) = b.build().expect("builds");
        assert_eq!(warnings.len(), 1);
        assert_eq!(t.parents(t.lookup("A").expect("A")), &[t.root()]);
    }

    #[test]
    fn empty_builder_has_no_classes() {
        assert_eq!(
            TaxonomyBuilder::new().build().err(),
            Some(OntologyError::NoClasses)
        );
    }

    #[test]
    fn unknown_references_are_echoed_cut_and_long_ones_get_no_suggestions() {
        let t = household();
        let long = format!("Apple{}", "é".repeat(5_000));
        match t.lookup(&long) {
            Err(LookupError::Unknown { name, suggestions }) => {
                assert_eq!(name.chars().count(), crate::ontology::MAX_ECHOED_CHARS + 1);
                assert!(name.starts_with("Appleéé") && name.ends_with('…'), "{name}");
                assert!(suggestions.is_empty());
            }
            other => panic!("expected unknown, got {other:?}"),
        }
        let short = "Oragne";
        match t.lookup(short) {
            Err(LookupError::Unknown { name, suggestions }) => {
                assert_eq!(name, short);
                assert_eq!(suggestions, vec!["Orange".to_string()]);
            }
            other => panic!("expected unknown, got {other:?}"),
        }
        // Full IRIs resolve without a name lookup; unknown ones are None.
        assert_eq!(t.find(&iri("Apple")), Some(id(&t, "Apple")));
        assert_eq!(t.find("Apple"), None);
        assert_eq!(t.suggest(&iri("Aple"), 3), vec!["Apple".to_string()]);
    }

    #[test]
    fn lookup_by_iri_local_name_ambiguity_and_suggestions() {
        let mut b = TaxonomyBuilder::new();
        b.declare_class("http://a.org/x#Cup");
        b.declare_class("http://b.org/y/Cup");
        b.declare_class("http://a.org/x#Apple");
        b.set_label("http://a.org/x#Apple", "Apfel", Some("de"));
        b.set_label("http://a.org/x#Apple", "apple", Some("en"));
        let (t, _) = b.build().expect("builds");
        let apple = t.lookup("Apple").expect("unique local name");
        assert_eq!(t.lookup("http://a.org/x#Apple"), Ok(apple));
        assert_eq!(t.label(apple), Some("apple"));
        match t.lookup("Cup") {
            Err(LookupError::Ambiguous { iris, .. }) => {
                assert_eq!(iris, vec!["http://a.org/x#Cup", "http://b.org/y/Cup"])
            }
            other => panic!("expected ambiguity, got {other:?}"),
        }
        assert!(t.lookup("http://b.org/y/Cup").is_ok());
        match t.lookup("Aple") {
            Err(LookupError::Unknown { suggestions, .. }) => {
                assert_eq!(suggestions, vec!["Apple".to_string()])
            }
            other => panic!("expected unknown, got {other:?}"),
        }
    }

    fn chain(classes: usize) -> TaxonomyBuilder {
        let mut b = TaxonomyBuilder::new();
        b.declare_class(&iri("C0"));
        for i in 1..classes {
            b.add_subclass(&iri(&format!("C{i}")), &iri(&format!("C{}", i - 1)));
        }
        b
    }

    /// `layers` layers of `width` classes; every class below the first has
    /// every class of the layer above as a parent, so the number of paths
    /// to the top grows as width^depth while the ancestors grow linearly.
    fn ladder(width: usize, layers: usize) -> TaxonomyBuilder {
        let mut b = TaxonomyBuilder::new();
        for k in 0..width {
            b.declare_class(&iri(&format!("L0_{k}")));
        }
        for l in 1..layers {
            for k in 0..width {
                for j in 0..width {
                    b.add_subclass(&iri(&format!("L{l}_{k}")), &iri(&format!("L{}_{j}", l - 1)));
                }
            }
        }
        b
    }

    fn total_entries(t: &Taxonomy) -> usize {
        t.classes().map(|c| t.ancestors(c).len()).sum()
    }

    #[test]
    fn a_long_chain_is_refused_before_its_ancestor_lists_are_built() {
        // Chains of 30,000 and 1,000,000 classes need 450 million and 5e11
        // entries; the budget (small here to keep debug runs short) stops
        // the build a few thousand classes in.
        let budget = 2_000_000;
        for n in [30_000usize, 1_000_000] {
            match chain(n).build_within(budget) {
                Err(OntologyError::TooManyAncestorEntries {
                    limit,
                    stored,
                    classes_done,
                    classes,
                    class,
                }) => {
                    assert_eq!(limit, budget);
                    assert_eq!(classes, n + 1, "owl:Thing included");
                    // Thing and C0..C{k-1} were stored: 1 + 2 + ... + (k+1)
                    // entries; C{k} needs k + 2 more.
                    let k = classes_done - 1;
                    assert_eq!(stored, (k + 1) * (k + 2) / 2);
                    assert!(stored <= limit && stored + k + 2 > limit);
                    assert_eq!(class, iri(&format!("C{k}")));
                }
                other => panic!("expected the ancestor budget to refuse, got {other:?}"),
            }
        }
        let message = chain(30_000)
            .build_within(budget)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        for part in [
            "--max-ancestor-entries",
            "SUITGRAPH_MAX_ANCESTOR_ENTRIES",
            "more than 2000000 ancestor entries",
            "of 30001 classes",
        ] {
            assert!(message.contains(part), "{part}: {message}");
        }
        // The default budget holds a 1M-class balanced tree (about 8M
        // entries) but not a 30k chain.
        const { assert!(DEFAULT_MAX_ANCESTOR_ENTRIES < 30_000 * 30_001 / 2) };
        const { assert!(DEFAULT_MAX_ANCESTOR_ENTRIES > 8_000_000) };
    }

    #[test]
    fn the_budget_is_the_exact_number_of_entries() {
        for builder in [|| chain(300), || ladder(2, 40), || ladder(5, 12)] {
            let (t, _) = builder().build().expect("fits the default budget");
            let exact = total_entries(&t);
            let (again, _) = builder()
                .build_within(exact)
                .expect("exact budget suffices");
            assert_eq!(total_entries(&again), exact);
            assert!(matches!(
                builder().build_within(exact - 1),
                Err(OntologyError::TooManyAncestorEntries { .. })
            ));
        }
    }

    #[test]
    fn wide_ladders_are_charged_for_ancestors_not_paths() {
        // Width 2, 600 layers: 2^599 paths to the top but only 2d + 2
        // ancestors per class on layer d, 360,000 entries in all.
        for (width, layers) in [(2usize, 600usize), (3, 200), (8, 40)] {
            let (t, _) = ladder(width, layers)
                .build()
                .unwrap_or_else(|e| panic!("width {width}: {e}"));
            let bottom = id(&t, &format!("L{}_0", layers - 1));
            assert_eq!(t.depth(bottom) as usize, layers + 1);
            assert_eq!(t.ancestors(bottom).len(), width * (layers - 1) + 2);
            let top = id(&t, &format!("L0_{}", width - 1));
            let dist = t
                .ancestors(bottom)
                .iter()
                .find(|(c, _)| *c == top)
                .map(|x| x.1);
            assert_eq!(dist, Some(layers as u32 - 1));
            let per_layer: usize = (0..layers).map(|l| width * (width * l + 2)).sum();
            assert_eq!(total_entries(&t), per_layer + 1, "width {width}");
            let other = id(&t, &format!("L{}_1", layers - 1));
            // Same parents: the LCS is a parent, one step from each.
            let s = t.similarity_detail(bottom, other);
            assert_eq!(s.depth_lcs as usize, layers);
        }
    }
}

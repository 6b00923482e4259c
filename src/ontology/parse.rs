//! Reading RDF/XML and Turtle documents into a [`Taxonomy`].
//!
//! Only three kinds of triple matter for the hierarchy: `rdf:type
//! owl:Class | rdfs:Class`, `rdfs:subClassOf` between two IRIs, and
//! `rdfs:label` literals. Everything else (properties, individuals,
//! `owl:Restriction` superclasses, which are blank nodes) is skipped. The
//! statements go to the [`TaxonomyBuilder`] in document order, and since
//! `add_subclass` declares both ends, a class's type triple may come before
//! or after its subClassOf triples.
//!
//! RDF/XML passes through the `guard` module first: oxrdfxml would
//! otherwise expand DTD entities without bound.

use std::ops::Range;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use oxrdf::{NamedOrBlankNode, Term, Triple};
use oxrdfxml::RdfXmlParser;
use oxttl::TurtleParser;

use super::{OWL_THING, OntologyError, Taxonomy, TaxonomyBuilder, guard};

const RDF_TYPE: &str = "http://www.w3.org/1999/02/22-rdf-syntax-ns#type";
const RDFS_SUBCLASS_OF: &str = "http://www.w3.org/2000/01/rdf-schema#subClassOf";
const RDFS_LABEL: &str = "http://www.w3.org/2000/01/rdf-schema#label";
const RDFS_CLASS: &str = "http://www.w3.org/2000/01/rdf-schema#Class";
const OWL_CLASS: &str = "http://www.w3.org/2002/07/owl#Class";
const OWL_NOTHING: &str = "http://www.w3.org/2002/07/owl#Nothing";
const OWL_EQUIVALENT_CLASS: &str = "http://www.w3.org/2002/07/owl#equivalentClass";

/// Most `owl:equivalentClass` pairs a load keeps: each is two IRIs held
/// until the upload has used them, and an IRI mapping is bounded anyway
/// (see the service's `MAX_IRI_MAP`). Past it the rest are counted in a
/// warning.
pub const MAX_EQUIVALENT_PAIRS: usize = 200_000;

/// An ontology syntax we can read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    RdfXml,
    Turtle,
}

impl Format {
    /// The format named by an HTTP media type, ignoring parameters such as
    /// `; charset=utf-8` and case. OWL/XML (`application/owl+xml`) is a
    /// different syntax from RDF/XML and is refused.
    pub fn from_media_type(mt: &str) -> Result<Format, OntologyError> {
        let essence = mt.split(';').next().unwrap_or("").trim();
        let is = |name: &str| essence.eq_ignore_ascii_case(name);
        if is("application/rdf+xml") || is("application/xml") || is("text/xml") {
            Ok(Format::RdfXml)
        } else if is("text/turtle") || is("application/x-turtle") {
            Ok(Format::Turtle)
        } else {
            Err(OntologyError::UnsupportedFormat(mt.trim().to_string()))
        }
    }

    /// The format implied by a file extension: `.owl`, `.rdf`, `.xml` are
    /// RDF/XML (what Protege writes to `.owl`), `.ttl` is Turtle.
    pub fn from_path(path: &Path) -> Result<Format, OntologyError> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        let is = |name: &str| ext.eq_ignore_ascii_case(name);
        if is("owl") || is("rdf") || is("xml") {
            Ok(Format::RdfXml)
        } else if is("ttl") {
            Ok(Format::Turtle)
        } else {
            let shown = path.file_name().unwrap_or(path.as_os_str());
            Err(OntologyError::UnsupportedFormat(
                shown.to_string_lossy().into_owned(),
            ))
        }
    }

    /// The name used in messages.
    pub fn name(self) -> &'static str {
        match self {
            Format::RdfXml => "RDF/XML",
            Format::Turtle => "Turtle",
        }
    }
}

/// Bounds on what one document may cost to load.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Largest document accepted, in bytes; checked before any parsing.
    pub max_bytes: usize,
    /// Most classes a taxonomy may have (`owl:Thing` not counted unless named).
    pub max_classes: usize,
    /// Most `<!ENTITY` declarations an RDF/XML DTD may have.
    pub max_entities: usize,
    /// Most bytes of text that entity expansion may produce in total.
    pub max_entity_expansion: usize,
    /// Most entries all ancestor lists together may hold (8 bytes each);
    /// see [`TaxonomyBuilder::build_within`].
    pub max_ancestor_entries: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_bytes: 512 * 1024 * 1024,
            max_classes: 5_000_000,
            max_entities: 1_000,
            max_entity_expansion: 64 * 1024 * 1024,
            max_ancestor_entries: super::taxonomy::DEFAULT_MAX_ANCESTOR_ENTRIES,
        }
    }
}

/// A loaded taxonomy and what was ignored on the way.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub taxonomy: Taxonomy,
    pub warnings: Vec<String>,
    /// `a owl:equivalentClass b` between two IRIs, in document order, as
    /// written (neither end is declared a class by it): an upload may turn
    /// them into an IRI mapping. Blank-node class expressions are skipped.
    pub equivalent_classes: Vec<(String, String)>,
}

/// Parses `bytes` as `format` and builds the class taxonomy.
pub fn load(bytes: &[u8], format: Format, limits: &Limits) -> Result<Loaded, OntologyError> {
    if bytes.len() > limits.max_bytes {
        return Err(OntologyError::TooLarge {
            size: bytes.len(),
            limit: limits.max_bytes,
        });
    }
    let mut collector = Collector::new(limits.max_classes, limits.max_ancestor_entries);
    match format {
        Format::RdfXml => {
            // oxrdfxml expands DTD entities without bound (and aborts the
            // process on a billion-laughs document), so it must not see one.
            guard::check(bytes, limits)?;
            drive(bytes.len(), &mut collector, |emit| {
                parse_rdfxml(bytes, emit)
            })?;
        }
        Format::Turtle => drive(bytes.len(), &mut collector, |emit| {
            parse_turtle(bytes, emit)
        })?,
    }
    collector.finish()
}

/// Calls `emit` with each triple in document order until it returns false;
/// returns the first syntax error.
fn parse_rdfxml(bytes: &[u8], emit: &mut dyn FnMut(Triple) -> bool) -> Result<(), OntologyError> {
    let mut parser = RdfXmlParser::new().for_slice(bytes);
    while let Some(triple) = parser.next() {
        match triple {
            Ok(t) => {
                if !emit(t) {
                    return Ok(());
                }
            }
            Err(e) => {
                // oxrdfxml only knows how far it has read, which is the end
                // of the offending event: the right line, no useful column.
                let at = usize::try_from(parser.buffer_position()).unwrap_or(usize::MAX);
                return Err(OntologyError::Syntax {
                    format: Format::RdfXml.name(),
                    message: e.to_string(),
                    line: Some(guard::line_at(bytes, at)),
                    column: None,
                });
            }
        }
    }
    Ok(())
}

/// As [`parse_rdfxml`], for Turtle.
fn parse_turtle(bytes: &[u8], emit: &mut dyn FnMut(Triple) -> bool) -> Result<(), OntologyError> {
    for triple in TurtleParser::new().for_slice(bytes) {
        match triple {
            Ok(t) => {
                if !emit(t) {
                    return Ok(());
                }
            }
            Err(e) => {
                // oxttl counts lines and columns from 0.
                let start = e.location().start;
                return Err(OntologyError::Syntax {
                    format: Format::Turtle.name(),
                    message: e.message().to_string(),
                    line: Some(start.line + 1),
                    column: Some(start.column + 1),
                });
            }
        }
    }
    Ok(())
}

/// The triples the hierarchy is made of, borrowed from a triple or a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Statement<'a> {
    /// `subject rdf:type owl:Class` (or `rdfs:Class`).
    Class(&'a str),
    /// `child rdfs:subClassOf parent`, both IRIs.
    SubClassOf(&'a str, &'a str),
    /// `subject rdfs:label "value"@language`.
    Label(&'a str, &'a str, Option<&'a str>),
    /// `a owl:equivalentClass b`, both IRIs.
    EquivalentClass(&'a str, &'a str),
}

impl<'a> Statement<'a> {
    /// The statement `t` makes, if it is one we read.
    fn of(t: &'a Triple) -> Option<Self> {
        // Blank-node subjects are class expressions (restrictions, unions,
        // AllDisjointClasses), never named classes.
        let NamedOrBlankNode::NamedNode(subject) = &t.subject else {
            return None;
        };
        let subject = subject.as_str();
        match (t.predicate.as_str(), &t.object) {
            (RDF_TYPE, Term::NamedNode(class))
                if class.as_str() == OWL_CLASS || class.as_str() == RDFS_CLASS =>
            {
                Some(Statement::Class(subject))
            }
            // A blank-node superclass is an owl:Restriction or another
            // anonymous expression: not a hierarchy edge.
            (RDFS_SUBCLASS_OF, Term::NamedNode(parent)) => {
                Some(Statement::SubClassOf(subject, parent.as_str()))
            }
            (RDFS_LABEL, Term::Literal(label)) => {
                Some(Statement::Label(subject, label.value(), label.language()))
            }
            // A blank-node object is a restriction or another anonymous
            // expression, which names no class to map to.
            (OWL_EQUIVALENT_CLASS, Term::NamedNode(other)) => {
                Some(Statement::EquivalentClass(subject, other.as_str()))
            }
            _ => None,
        }
    }
}

/// Below this size a document is parsed and collected on the caller's thread.
const PIPELINE_MIN_BYTES: usize = 1 << 20;
/// Statements per batch handed from the parsing thread to the collecting one.
const BATCH_STATEMENTS: usize = 4096;
/// Batches in flight; bounds the memory the pipeline holds.
const BATCHES_IN_FLIGHT: usize = 4;

/// Statements with their strings packed into one buffer, so that the
/// parsing thread frees every triple it allocated and the collecting
/// thread frees one buffer per batch instead of three strings per triple.
#[derive(Debug)]
struct Batch {
    text: String,
    items: Vec<Item>,
}

#[derive(Debug)]
enum Item {
    Class(Range<usize>),
    SubClassOf(Range<usize>, Range<usize>),
    Label(Range<usize>, Range<usize>, Option<Range<usize>>),
    EquivalentClass(Range<usize>, Range<usize>),
}

impl Batch {
    /// An empty batch, sized for a full one.
    fn new() -> Self {
        Self {
            text: String::with_capacity(BATCH_STATEMENTS * 64),
            items: Vec::with_capacity(BATCH_STATEMENTS),
        }
    }

    fn put(&mut self, s: &str) -> Range<usize> {
        let start = self.text.len();
        self.text.push_str(s);
        start..self.text.len()
    }

    fn push(&mut self, statement: Statement<'_>) {
        let item = match statement {
            Statement::Class(c) => Item::Class(self.put(c)),
            Statement::SubClassOf(c, p) => Item::SubClassOf(self.put(c), self.put(p)),
            Statement::Label(c, v, l) => {
                Item::Label(self.put(c), self.put(v), l.map(|l| self.put(l)))
            }
            Statement::EquivalentClass(a, b) => Item::EquivalentClass(self.put(a), self.put(b)),
        };
        self.items.push(item);
    }

    fn statements(&self) -> impl Iterator<Item = Statement<'_>> {
        // Every range was cut from `text` by `put`, so `get` always succeeds.
        let s = |r: &Range<usize>| self.text.get(r.clone()).unwrap_or_default();
        self.items.iter().map(move |item| match item {
            Item::Class(c) => Statement::Class(s(c)),
            Item::SubClassOf(c, p) => Statement::SubClassOf(s(c), s(p)),
            Item::Label(c, v, l) => Statement::Label(s(c), s(v), l.as_ref().map(s)),
            Item::EquivalentClass(a, b) => Statement::EquivalentClass(s(a), s(b)),
        })
    }
}

/// Runs `parse` and feeds the triples it emits to `collector`, with the
/// same result as doing both in turn: the first error in document order.
///
/// Parsing and interning classes cost about the same on a large document,
/// so above [`PIPELINE_MIN_BYTES`] the parser runs on a second thread and
/// hands over batches of the statements that matter; on two cores that
/// takes about a third off the load time of a million-class ontology.
fn drive<P>(len: usize, collector: &mut Collector, parse: P) -> Result<(), OntologyError>
where
    P: FnOnce(&mut dyn FnMut(Triple) -> bool) -> Result<(), OntologyError> + Send,
{
    if len < PIPELINE_MIN_BYTES {
        return drive_inline(collector, parse);
    }
    // Set when the collector fails, so the parser stops even if the rest of
    // the document would never fill another batch.
    let stop = AtomicBool::new(false);
    let stop = &stop;
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Batch>(BATCHES_IN_FLIGHT);
        // `parse` goes over only once the thread exists, so that it is
        // still ours to run inline if spawning fails.
        let (start_tx, start_rx) = std::sync::mpsc::channel::<P>();
        let worker = std::thread::Builder::new()
            .name("ontology-parse".into())
            .spawn_scoped(scope, move || {
                let Ok(parse) = start_rx.recv() else {
                    return Ok(());
                };
                let mut batch = Batch::new();
                let mut open = true;
                let result = parse(&mut |t| {
                    if stop.load(Ordering::Relaxed) {
                        return false;
                    }
                    if let Some(statement) = Statement::of(&t) {
                        batch.push(statement);
                        if batch.items.len() == BATCH_STATEMENTS {
                            let full = std::mem::replace(&mut batch, Batch::new());
                            // A closed channel means the collector failed.
                            open = tx.send(full).is_ok();
                        }
                    }
                    open
                });
                if open && !batch.items.is_empty() {
                    // Statements before a syntax error still count: a class
                    // limit hit earlier in the document is reported first.
                    let _ = tx.send(batch);
                }
                result
            });
        let Ok(worker) = worker else {
            drop(rx);
            return drive_inline(collector, parse);
        };
        if start_tx.send(parse).is_err() {
            return worker_result(worker.join());
        }
        for batch in rx {
            for statement in batch.statements() {
                if let Err(e) = collector.add(statement) {
                    // The scope waits for the parser, which stops at its
                    // next triple.
                    stop.store(true, Ordering::Relaxed);
                    return Err(e);
                }
            }
        }
        worker_result(worker.join())
    })
}

fn drive_inline<P>(collector: &mut Collector, parse: P) -> Result<(), OntologyError>
where
    P: FnOnce(&mut dyn FnMut(Triple) -> bool) -> Result<(), OntologyError>,
{
    let mut failed = None;
    let result = parse(&mut |t| {
        let Some(statement) = Statement::of(&t) else {
            return true;
        };
        match collector.add(statement) {
            Ok(()) => true,
            Err(e) => {
                failed = Some(e);
                false
            }
        }
    });
    match failed {
        Some(e) => Err(e),
        None => result,
    }
}

fn worker_result(
    joined: std::thread::Result<Result<(), OntologyError>>,
) -> Result<(), OntologyError> {
    // A panic in the parser is a bug there; keep it a panic, as it would be
    // without the thread.
    joined.unwrap_or_else(|panic| std::panic::resume_unwind(panic))
}

/// Feeds the hierarchy statements of a document to the builder.
struct Collector {
    builder: TaxonomyBuilder,
    max_classes: usize,
    max_ancestor_entries: usize,
    /// Statements dropped because they make owl:Nothing a class or a parent.
    nothing: usize,
    /// `owl:Thing rdfs:subClassOf X` statements dropped (the root has no
    /// parent), and the first such X.
    thing_parents: usize,
    first_thing_parent: Option<String>,
    equivalent_classes: Vec<(String, String)>,
    /// `owl:equivalentClass` statements past [`MAX_EQUIVALENT_PAIRS`].
    equivalents_dropped: usize,
}

impl Collector {
    fn new(max_classes: usize, max_ancestor_entries: usize) -> Self {
        Self {
            builder: TaxonomyBuilder::new(),
            max_classes,
            max_ancestor_entries,
            nothing: 0,
            thing_parents: 0,
            first_thing_parent: None,
            equivalent_classes: Vec::new(),
            equivalents_dropped: 0,
        }
    }

    fn add(&mut self, statement: Statement<'_>) -> Result<(), OntologyError> {
        match statement {
            Statement::Class(OWL_NOTHING) => self.nothing += 1,
            Statement::Class(class) => self.builder.declare_class(class),
            Statement::SubClassOf(OWL_NOTHING, _) => self.nothing += 1,
            Statement::SubClassOf(child, OWL_NOTHING) => {
                // The child is still a class, just not under the empty one.
                self.nothing += 1;
                self.builder.declare_class(child);
            }
            // Protege writes `owl:Thing rdfs:subClassOf owl:Thing`; that one
            // is trivially true, not worth a warning.
            Statement::SubClassOf(OWL_THING, OWL_THING) => {}
            Statement::SubClassOf(OWL_THING, parent) => {
                self.thing_parents += 1;
                if self.first_thing_parent.is_none() {
                    self.first_thing_parent = Some(parent.to_string());
                }
            }
            Statement::SubClassOf(child, parent) => self.builder.add_subclass(child, parent),
            Statement::Label(subject, value, language) => {
                self.builder.set_label(subject, value, language);
                return Ok(());
            }
            Statement::EquivalentClass(a, b) => {
                // `:A owl:equivalentClass :A` maps nothing.
                if a != b {
                    if self.equivalent_classes.len() < MAX_EQUIVALENT_PAIRS {
                        self.equivalent_classes.push((a.to_string(), b.to_string()));
                    } else {
                        self.equivalents_dropped += 1;
                    }
                }
                return Ok(());
            }
        }
        let count = self.builder.class_count();
        if count > self.max_classes {
            // Stop here rather than intern classes we will refuse anyway.
            return Err(OntologyError::TooManyClasses {
                count,
                limit: self.max_classes,
            });
        }
        Ok(())
    }

    fn finish(self) -> Result<Loaded, OntologyError> {
        let mut warnings = Vec::new();
        if self.nothing > 0 {
            warnings.push(format!(
                "ignored {} statement(s) making owl:Nothing a class or a superclass: \
                 the empty class is not part of the hierarchy",
                self.nothing
            ));
        }
        if let Some(first) = &self.first_thing_parent {
            warnings.push(format!(
                "ignored {} 'owl:Thing rdfs:subClassOf' statement(s) (first: {first}): \
                 owl:Thing is the root",
                self.thing_parents
            ));
        }
        if self.equivalents_dropped > 0 {
            warnings.push(format!(
                "ignored {} owl:equivalentClass statement(s) past the first {MAX_EQUIVALENT_PAIRS}: \
                 they are not used as an IRI mapping",
                self.equivalents_dropped
            ));
        }
        let (taxonomy, built) = self.builder.build_within(self.max_ancestor_entries)?;
        warnings.extend(built);
        Ok(Loaded {
            taxonomy,
            warnings,
            equivalent_classes: self.equivalent_classes,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const EX: &str = "http://example.org/o#";

    fn rdfxml(body: &str) -> String {
        format!(
            r#"<?xml version="1.0"?>
<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"
         xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#"
         xmlns:owl="http://www.w3.org/2002/07/owl#"
         xml:base="http://example.org/o">
{body}
</rdf:RDF>
"#
        )
    }

    fn turtle(body: &str) -> String {
        format!(
            "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
             @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
             @prefix : <{EX}> .\n{body}\n"
        )
    }

    fn ok(text: &str, format: Format) -> Loaded {
        match load(text.as_bytes(), format, &Limits::default()) {
            Ok(l) => l,
            Err(e) => panic!("expected to load, got {e}"),
        }
    }

    fn parents(t: &Taxonomy, name: &str) -> Vec<String> {
        let c = t.lookup(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        t.parents(c)
            .iter()
            .map(|&p| t.name(p).to_string())
            .collect()
    }

    /// A small Protege-style document: DOCTYPE entities, xml:base, rdf:ID,
    /// nested descriptions, a restriction superclass and a disjointness axiom.
    const PROTEGE: &str = r##"<?xml version="1.0"?>
<!DOCTYPE rdf:RDF [
    <!ENTITY owl "http://www.w3.org/2002/07/owl#" >
    <!ENTITY o "http://example.org/o#" >
]>
<rdf:RDF xmlns="http://example.org/o#"
     xml:base="http://example.org/o"
     xmlns:owl="http://www.w3.org/2002/07/owl#"
     xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"
     xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#">
    <owl:Ontology rdf:about="http://example.org/o"/>
    <owl:ObjectProperty rdf:about="&o;hasPart"/>
    <owl:Class rdf:about="&o;Object"/>
    <owl:Class rdf:about="&o;Food">
        <rdfs:subClassOf rdf:resource="&o;Object"/>
        <rdfs:label xml:lang="de">Essen</rdfs:label>
        <rdfs:label xml:lang="en">food</rdfs:label>
    </owl:Class>
    <owl:Class rdf:ID="Fruit">
        <rdfs:subClassOf>
            <owl:Class rdf:about="#Food"/>
        </rdfs:subClassOf>
        <rdfs:subClassOf>
            <owl:Restriction>
                <owl:onProperty rdf:resource="&o;hasPart"/>
                <owl:someValuesFrom rdf:resource="&o;Seed"/>
            </owl:Restriction>
        </rdfs:subClassOf>
    </owl:Class>
    <rdf:Description rdf:about="&o;Apple">
        <rdfs:subClassOf rdf:resource="&o;Fruit"/>
        <rdf:type rdf:resource="&owl;Class"/>
    </rdf:Description>
    <owl:Class rdf:about="Seed"/>
    <rdf:Description>
        <rdf:type rdf:resource="&owl;AllDisjointClasses"/>
        <owl:members rdf:parseType="Collection">
            <rdf:Description rdf:about="&o;Food"/>
            <rdf:Description rdf:about="&o;Seed"/>
        </owl:members>
    </rdf:Description>
</rdf:RDF>
"##;

    #[test]
    fn protege_style_rdfxml() {
        let l = ok(PROTEGE, Format::RdfXml);
        assert!(l.warnings.is_empty(), "{:?}", l.warnings);
        let t = &l.taxonomy;
        // Object, Food, Fruit, Apple, Seed and owl:Thing; no blank node.
        assert_eq!(t.len(), 6);
        assert!(t.classes().all(|c| t.iri(c).starts_with("http://")));
        assert_eq!(parents(t, "Apple"), ["Fruit"]);
        assert_eq!(parents(t, "Fruit"), ["Food"]);
        assert_eq!(parents(t, "Food"), ["Object"]);
        assert_eq!(parents(t, "Object"), ["Thing"]);
        assert_eq!(parents(t, "Seed"), ["Thing"]);
        assert!(t.lookup("hasPart").is_err());
        assert_eq!(
            t.iri(t.lookup("Fruit").unwrap()),
            "http://example.org/o#Fruit"
        );
        assert_eq!(t.label(t.lookup("Food").unwrap()), Some("food"));
        assert_eq!(t.depth(t.lookup("Apple").unwrap()), 5);
    }

    #[test]
    fn equivalent_classes_between_iris_are_reported_not_declared() {
        let ttl = turtle(
            ":Apple a owl:Class ; owl:equivalentClass <http://old.example/o#Apple> .\n\
             <http://old.example/o#Pear> owl:equivalentClass :Pear .\n\
             :Pear a owl:Class .\n\
             :Fruit a owl:Class ; owl:equivalentClass [ a owl:Restriction ] , :Fruit .",
        );
        let l = ok(&ttl, Format::Turtle);
        assert_eq!(
            l.equivalent_classes,
            [
                (
                    format!("{EX}Apple"),
                    "http://old.example/o#Apple".to_string()
                ),
                ("http://old.example/o#Pear".to_string(), format!("{EX}Pear")),
            ]
        );
        // The old IRIs did not become classes of the new taxonomy.
        assert!(l.taxonomy.find("http://old.example/o#Apple").is_none());
        assert!(l.taxonomy.find("http://old.example/o#Pear").is_none());
        let xml = rdfxml(
            r##"<owl:Class rdf:about="#Apple"><owl:equivalentClass rdf:resource="http://old.example/o#Apple"/></owl:Class>"##,
        );
        let l = ok(&xml, Format::RdfXml);
        assert_eq!(
            l.equivalent_classes,
            [(
                format!("{EX}Apple"),
                "http://old.example/o#Apple".to_string()
            )]
        );
    }

    #[test]
    fn turtle_matches() {
        let l = ok(
            &turtle(
                ":Object a owl:Class .\n\
                 :Food rdfs:subClassOf :Object ; rdfs:label \"Food\"@en .\n\
                 :Apple a rdfs:Class ; rdfs:subClassOf :Food , [ a owl:Restriction ] .\n\
                 [] a owl:Class .",
            ),
            Format::Turtle,
        );
        let t = &l.taxonomy;
        assert_eq!(t.len(), 4);
        assert_eq!(parents(t, "Apple"), ["Food"]);
        assert_eq!(t.label(t.lookup("Food").unwrap()), Some("Food"));
    }

    #[test]
    fn type_after_subclass_and_explicit_thing_parent() {
        let l = ok(
            &rdfxml(&format!(
                r#"<rdf:Description rdf:about="{EX}B"><rdfs:subClassOf rdf:resource="{EX}A"/></rdf:Description>
<rdf:Description rdf:about="{EX}A"><rdfs:subClassOf rdf:resource="http://www.w3.org/2002/07/owl#Thing"/></rdf:Description>
<owl:Class rdf:about="{EX}B"/>"#
            )),
            Format::RdfXml,
        );
        let t = &l.taxonomy;
        assert_eq!(t.len(), 3);
        assert_eq!(parents(t, "A"), ["Thing"]);
        assert_eq!(t.stats().subclass_edges, 1);
    }

    #[test]
    fn owl_nothing_is_ignored_with_a_warning() {
        let l = ok(
            &turtle(
                "owl:Nothing a owl:Class ; rdfs:subClassOf :A .\n\
                 :A a owl:Class .\n:B rdfs:subClassOf owl:Nothing .\n\
                 owl:Thing rdfs:subClassOf :A .",
            ),
            Format::Turtle,
        );
        let t = &l.taxonomy;
        assert!(t.lookup("Nothing").is_err());
        assert_eq!(parents(t, "B"), ["Thing"]);
        assert_eq!(parents(t, "A"), ["Thing"]);
        assert_eq!(l.warnings.len(), 2, "{:?}", l.warnings);
        assert!(l.warnings[0].contains("owl:Nothing"), "{:?}", l.warnings);
        assert!(
            l.warnings[1].contains("owl:Thing is the root"),
            "{:?}",
            l.warnings
        );
    }

    #[test]
    fn errors() {
        let limits = Limits::default();
        let e = load(rdfxml("").as_bytes(), Format::RdfXml, &limits).unwrap_err();
        assert_eq!(e, OntologyError::NoClasses);
        let e = load(b"", Format::Turtle, &limits).unwrap_err();
        assert_eq!(e, OntologyError::NoClasses);

        let cyclic = turtle(":A rdfs:subClassOf :B .\n:B rdfs:subClassOf :A .");
        match load(cyclic.as_bytes(), Format::Turtle, &limits) {
            Err(OntologyError::Cycle { classes }) => assert_eq!(classes.len(), 3),
            other => panic!("{other:?}"),
        }

        let tight = Limits {
            max_bytes: 10,
            ..Limits::default()
        };
        let e = load(b"12345678901", Format::Turtle, &tight).unwrap_err();
        assert_eq!(
            e,
            OntologyError::TooLarge {
                size: 11,
                limit: 10
            }
        );

        let few = Limits {
            max_classes: 2,
            ..Limits::default()
        };
        let three = turtle(":A a owl:Class . :B a owl:Class . :C a owl:Class .");
        let e = load(three.as_bytes(), Format::Turtle, &few).unwrap_err();
        assert_eq!(e, OntologyError::TooManyClasses { count: 3, limit: 2 });
        let two = turtle(":A a owl:Class . :B a owl:Class .");
        assert!(load(two.as_bytes(), Format::Turtle, &few).is_ok());
    }

    #[test]
    fn syntax_errors_carry_lines() {
        let limits = Limits::default();
        let bad_xml = rdfxml("<owl:Class rdf:about=\"http://e/A\">\n</owl:Thing>");
        match load(bad_xml.as_bytes(), Format::RdfXml, &limits) {
            Err(OntologyError::Syntax {
                format: "RDF/XML",
                line: Some(7),
                message,
                ..
            }) => assert!(!message.is_empty()),
            other => panic!("{other:?}"),
        }
        let bad_ttl = turtle(":A a owl:Class .\n:B a owl:Class ;; ]");
        match load(bad_ttl.as_bytes(), Format::Turtle, &limits) {
            Err(OntologyError::Syntax {
                format: "Turtle",
                line: Some(5),
                column: Some(_),
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        let not_utf8 = b"@prefix : <http://e/> .\n:A a \xff\xfe .";
        assert!(matches!(
            load(not_utf8, Format::Turtle, &limits),
            Err(OntologyError::Syntax { .. })
        ));
        let not_utf8 =
            b"<rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\">\xff</rdf:RDF>";
        assert!(matches!(
            load(not_utf8, Format::RdfXml, &limits),
            Err(OntologyError::Syntax { .. })
        ));
    }

    #[test]
    fn unsafe_dtd_is_refused_before_parsing() {
        let laughs = "<!DOCTYPE r [<!ENTITY a \"&b;\"><!ENTITY b \"&a;\">]><r>&a;</r>";
        assert!(matches!(
            load(laughs.as_bytes(), Format::RdfXml, &Limits::default()),
            Err(OntologyError::UnsafeDtd(_))
        ));
    }

    #[test]
    fn formats() {
        for (mt, f) in [
            ("application/rdf+xml", Format::RdfXml),
            ("Application/RDF+XML; charset=utf-8", Format::RdfXml),
            ("application/xml", Format::RdfXml),
            ("text/xml;charset=UTF-8", Format::RdfXml),
            ("text/turtle", Format::Turtle),
            (" TEXT/Turtle ; charset=utf-8", Format::Turtle),
            ("application/x-turtle", Format::Turtle),
        ] {
            assert_eq!(Format::from_media_type(mt), Ok(f), "{mt}");
        }
        for mt in [
            "application/owl+xml",
            "application/ld+json",
            "",
            "text/plain",
        ] {
            assert!(
                matches!(
                    Format::from_media_type(mt),
                    Err(OntologyError::UnsupportedFormat(_))
                ),
                "{mt}"
            );
        }
        for (p, f) in [
            ("a/b.owl", Format::RdfXml),
            ("x.RDF", Format::RdfXml),
            ("x.xml", Format::RdfXml),
            ("x.ttl", Format::Turtle),
        ] {
            assert_eq!(Format::from_path(Path::new(p)), Ok(f), "{p}");
        }
        assert_eq!(
            Format::from_path(Path::new("dir/onto.owx")),
            Err(OntologyError::UnsupportedFormat("onto.owx".into()))
        );
        assert!(Format::from_path(Path::new("noext")).is_err());
        assert_eq!(Format::RdfXml.name(), "RDF/XML");
        assert_eq!(Format::Turtle.name(), "Turtle");
    }

    #[test]
    fn large_documents_go_through_the_pipeline_with_the_same_results() {
        use crate::ontology::generate::{tree_rdfxml, tree_turtle};
        let xml = tree_rdfxml(15_000, 10);
        let ttl = tree_turtle(15_000, 10);
        assert!(xml.len() > PIPELINE_MIN_BYTES && ttl.len() > PIPELINE_MIN_BYTES);
        let a = ok(&xml, Format::RdfXml).taxonomy;
        let b = ok(&ttl, Format::Turtle).taxonomy;
        assert_eq!(a.len(), 15_001);
        assert_eq!(a.stats(), b.stats());
        let small = ok(&tree_rdfxml(2_000, 10), Format::RdfXml).taxonomy;
        assert_eq!(
            small.depth(small.lookup("C1999").unwrap()),
            a.depth(a.lookup("C1999").unwrap())
        );

        // A syntax error on the last line (after the root element), after every class.
        let lines = xml.lines().count() as u64;
        let broken = format!("{}</owl:Thing>\n", xml.trim_end());
        match load(broken.as_bytes(), Format::RdfXml, &Limits::default()) {
            Err(OntologyError::Syntax { line, .. }) => assert_eq!(line, Some(lines)),
            other => panic!("{other:?}"),
        }
        let broken_ttl = format!("{ttl}:x :y\n");
        match load(broken_ttl.as_bytes(), Format::Turtle, &Limits::default()) {
            Err(OntologyError::Syntax { line, .. }) => {
                assert_eq!(line, Some(ttl.lines().count() as u64 + 2))
            }
            other => panic!("{other:?}"),
        }
        // Whichever comes first in the document wins, as without a pipeline.
        let few = Limits {
            max_classes: 100,
            ..Limits::default()
        };
        let e = load(broken.as_bytes(), Format::RdfXml, &few).unwrap_err();
        assert_eq!(
            e,
            OntologyError::TooManyClasses {
                count: 101,
                limit: 100
            }
        );
        let early = xml.replacen("</owl:Class>", "</owl:Clas>", 3);
        let e = load(early.as_bytes(), Format::RdfXml, &few).unwrap_err();
        assert!(matches!(e, OntologyError::Syntax { .. }), "{e:?}");
    }

    #[test]
    fn batches_give_back_what_was_pushed() {
        let statements = [
            Statement::Class("http://e/A"),
            Statement::SubClassOf("http://e/B", "http://e/A"),
            Statement::Label("http://e/A", "ä label", Some("de-CH")),
            Statement::Label("http://e/B", "", None),
        ];
        let mut batch = Batch::new();
        for s in statements {
            batch.push(s);
        }
        assert!(batch.statements().eq(statements));
    }

    const SEED_TURTLE: &str = "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
        @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
        @prefix : <http://example.org/o#> .\n\
        :Food a owl:Class ; rdfs:label \"food\"@en .\n\
        :Fruit rdfs:subClassOf :Food , [ a owl:Restriction ] .\n\
        :Apple rdfs:subClassOf :Fruit .\n";

    /// Applies (position, byte, kind) edits: overwrite, insert or delete.
    fn mutate(seed: &str, edits: &[(usize, u8, u8)]) -> Vec<u8> {
        let mut bytes = seed.as_bytes().to_vec();
        for &(pos, byte, kind) in edits {
            let at = pos % (bytes.len() + 1);
            match kind % 3 {
                0 if at < bytes.len() => bytes[at] = byte,
                1 => bytes.insert(at, byte),
                _ if at < bytes.len() => {
                    bytes.remove(at);
                }
                _ => bytes.push(byte),
            }
        }
        bytes
    }

    fn small_limits() -> Limits {
        Limits {
            max_bytes: 1 << 20,
            max_classes: 1_000,
            max_entities: 16,
            max_entity_expansion: 1 << 16,
            max_ancestor_entries: 100_000,
        }
    }

    /// Bytes that make the mutations hit XML, DTD and Turtle structure.
    fn syntax_byte() -> impl Strategy<Value = u8> {
        prop_oneof![
            any::<u8>(),
            prop::sample::select(b"<>&;\"'[]!%#:.,@_ \n/=-?".to_vec()),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
            let _ = load(&bytes, Format::RdfXml, &small_limits());
            let _ = load(&bytes, Format::Turtle, &small_limits());
        }

        #[test]
        fn mutated_rdfxml_never_panics(
            edits in prop::collection::vec((any::<usize>(), syntax_byte(), any::<u8>()), 1..12)
        ) {
            let bytes = mutate(PROTEGE, &edits);
            let _ = load(&bytes, Format::RdfXml, &small_limits());
            let _ = load(&bytes, Format::RdfXml, &Limits::default());
        }

        #[test]
        fn mutated_turtle_never_panics(
            edits in prop::collection::vec((any::<usize>(), syntax_byte(), any::<u8>()), 1..12)
        ) {
            let bytes = mutate(SEED_TURTLE, &edits);
            let _ = load(&bytes, Format::Turtle, &small_limits());
        }

        #[test]
        fn mutated_entity_chains_never_panic(
            depth in 1usize..12,
            fan in 1usize..12,
            edits in prop::collection::vec((any::<usize>(), syntax_byte(), any::<u8>()), 0..6)
        ) {
            // Billion-laughs shapes of random size, some of them damaged:
            // whatever the guard lets through must be cheap to parse.
            let mut dtd = String::from("<!ENTITY e0 \"ha\">");
            for i in 1..depth {
                dtd.push_str(&format!("<!ENTITY e{i} \"{}\">", format!("&e{};", i - 1).repeat(fan)));
            }
            let text = format!(
                "<!DOCTYPE rdf:RDF [{dtd}]>\n<rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\" \
                 xmlns:owl=\"http://www.w3.org/2002/07/owl#\"><owl:Class rdf:about=\"http://e/&e{};\"/></rdf:RDF>",
                depth - 1
            );
            let bytes = mutate(&text, &edits);
            let _ = load(&bytes, Format::RdfXml, &small_limits());
        }
    }
}

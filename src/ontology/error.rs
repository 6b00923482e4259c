use thiserror::Error;

/// Why an ontology document could not be turned into a taxonomy.
///
/// Every variant names the problem in words a knowledge-base operator can act
/// on; syntax errors carry the line (1-based) where the parser knows it.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum OntologyError {
    /// The document is larger than the configured limit.
    #[error("the document is {size} bytes, more than the limit of {limit} bytes")]
    TooLarge { size: usize, limit: usize },
    /// A DTD in the document declares something we refuse to expand
    /// (too many or too large entities, external or parameter entities).
    #[error("unsafe DTD: {0}")]
    UnsafeDtd(String),
    /// The bytes are not well-formed for the format.
    #[error("{format} syntax error{}: {message}", location(*line, *column))]
    Syntax {
        format: &'static str,
        message: String,
        line: Option<u64>,
        column: Option<u64>,
    },
    /// The document parsed but declares no class at all.
    #[error("the document declares no classes (no owl:Class, rdfs:Class or rdfs:subClassOf)")]
    NoClasses,
    /// `rdfs:subClassOf` edges form a cycle; the classes on one cycle are listed.
    #[error("rdfs:subClassOf cycle: {}", .classes.join(" -> "))]
    Cycle { classes: Vec<String> },
    /// More classes than the configured limit.
    #[error("the document declares at least {count} classes, more than the limit of {limit}")]
    TooManyClasses { count: usize, limit: usize },
    /// The ancestor lists would need more entries than the configured
    /// budget (`Limits::max_ancestor_entries`); refused before allocating them.
    #[error(
        "the class hierarchy needs more than {limit} ancestor entries, the limit set by \
         --max-ancestor-entries (SUITGRAPH_MAX_ANCESTOR_ENTRIES): {stored} were already stored \
         for {classes_done} of {classes} classes when {class} needed more. Every class keeps \
         all its ancestors, so the total grows with classes x depth (a long rdfs:subClassOf \
         chain of N classes needs N(N+1)/2)"
    )]
    TooManyAncestorEntries {
        limit: usize,
        stored: usize,
        classes_done: usize,
        classes: usize,
        class: String,
    },
    /// Memory for the ancestor lists could not be allocated (the budget is
    /// set higher than the process can hold).
    #[error(
        "could not allocate {bytes} bytes for the ancestor lists ({entries} entries stored so far, \
         at {class}): lower --max-ancestor-entries (SUITGRAPH_MAX_ANCESTOR_ENTRIES) so such an \
         ontology is refused up front"
    )]
    OutOfMemory {
        bytes: usize,
        entries: usize,
        class: String,
    },
    /// The format (media type or file extension) is not one we read.
    #[error(
        "unsupported ontology format '{0}': use RDF/XML (application/rdf+xml, .owl, .rdf) or Turtle (text/turtle, .ttl)"
    )]
    UnsupportedFormat(String),
}

fn location(line: Option<u64>, column: Option<u64>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(" at line {l}, column {c}"),
        (Some(l), None) => format!(" at line {l}"),
        _ => String::new(),
    }
}

/// Why a class reference did not resolve to exactly one class.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum LookupError {
    /// No class has this IRI or local name; `suggestions` are close local names.
    #[error("unknown class '{name}'{}", suggest(.suggestions))]
    Unknown {
        name: String,
        suggestions: Vec<String>,
    },
    /// The local name is shared by several classes; give one of the full IRIs.
    #[error("class name '{name}' is ambiguous; use one of the IRIs: {}", .iris.join(", "))]
    Ambiguous { name: String, iris: Vec<String> },
}

fn suggest(suggestions: &[String]) -> String {
    if suggestions.is_empty() {
        String::new()
    } else {
        format!(" (did you mean {}?)", suggestions.join(", "))
    }
}

/// Characters of a reference an error message repeats; the rest is cut.
pub const MAX_ECHOED_CHARS: usize = 200;

/// `text` for an error message: at most [`MAX_ECHOED_CHARS`] characters,
/// with an ellipsis when cut, so a huge reference is not echoed back whole.
pub fn excerpt(text: &str) -> String {
    match text.char_indices().nth(MAX_ECHOED_CHARS) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

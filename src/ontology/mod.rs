//! OWL class taxonomies: parsing RDF/XML and Turtle into a [`Taxonomy`], and the
//! pre-computed queries the paper needs (depth, LCS, Wu-Palmer similarity,
//! object clusters).
//!
//! The data model ([`Taxonomy`], [`TaxonomyBuilder`]) knows nothing about
//! formats; [`parse`] turns bytes into a builder. Nothing here does I/O beyond
//! reading the bytes it is handed.

mod error;
pub mod generate;
mod guard;
pub mod parse;
mod suggest;
mod taxonomy;

pub use error::{LookupError, MAX_ECHOED_CHARS, OntologyError, excerpt};
pub use parse::{Format, Limits, Loaded, load};
pub use suggest::MAX_SUGGEST_REFERENCE;
pub use taxonomy::{
    ClassId, ClassSet, ClusterMember, DEFAULT_MAX_ANCESTOR_ENTRIES, Relation, Similarity, Taxonomy,
    TaxonomyBuilder, TaxonomyStats,
};

/// The IRI of `owl:Thing`, the single root of every taxonomy.
pub const OWL_THING: &str = "http://www.w3.org/2002/07/owl#Thing";

/// The local name of an IRI: the text after `#`, or else after the last `/`.
///
/// Returns the whole IRI when it has neither, or when the part after the
/// separator is empty (an IRI such as `http://example.org/onto#`).
pub fn local_name(iri: &str) -> &str {
    let cut = iri
        .rfind('#')
        .or_else(|| iri.rfind('/'))
        .map(|i| &iri[i + 1..]);
    match cut {
        Some(name) if !name.is_empty() => name,
        _ => iri,
    }
}

#[cfg(test)]
mod tests {
    use super::local_name;

    #[test]
    fn local_names() {
        assert_eq!(local_name("http://apartment.owl#Apple"), "Apple");
        assert_eq!(local_name("http://example.org/onto/Apple"), "Apple");
        assert_eq!(local_name("http://example.org/a#b/c"), "b/c");
        assert_eq!(local_name("urn:x"), "urn:x");
        assert_eq!(
            local_name("http://example.org/onto#"),
            "http://example.org/onto#"
        );
    }
}

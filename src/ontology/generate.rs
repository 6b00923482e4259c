//! Deterministic synthetic ontologies for benchmarks and tests.
//!
//! # Shape
//!
//! Both generators write the same class hierarchy, only the syntax differs:
//!
//! * Classes `C0` .. `C{classes-1}` with IRIs `http://example.org/gen#C{i}`,
//!   numbered breadth-first, each typed `owl:Class` and labelled `class {i}`
//!   (plain literal). `owl:Thing` is not counted and never written.
//! * `C0` is the only top-level class: it has no `rdfs:subClassOf`, so the
//!   taxonomy hangs it under `owl:Thing` implicitly. Its depth is 2.
//! * For `i > 0` the first parent is `C{(i - 1) / branching}`: a balanced
//!   tree in which every level except the deepest is full. A class on level
//!   `L` (`C0` on level 0) has depth `L + 2`.
//! * Every class with `i % 50 == 0` and `i >= branching + 1` (so its first
//!   parent is not `C0`) gets a second parent: another class on the same
//!   level as the first parent, picked by rotating within that level by an
//!   amount derived from `i`. The level is full (it has children), so with
//!   `branching >= 2` such a class always exists; with `branching == 1` (a
//!   chain) levels have one class and no second parents are added. Both
//!   parents sit on one level and have smaller indices than the child, so
//!   the result is acyclic and depths are those of the tree.
//!
//! `branching == 0` is treated as 1. `classes == 0` gives a document with
//! an ontology header and no class, which loading rejects.
//!
//! Output is written into one `String` sized up front from an upper bound,
//! with no allocation per class, so a million classes take a fraction of a
//! second in a release build.

/// A balanced tree of `classes` named classes (owl:Thing not counted) with
/// the given branching factor, as RDF/XML. See the [module docs](self) for
/// the exact shape, including the second parent of every 50th class.
pub fn tree_rdfxml(classes: usize, branching: usize) -> String {
    let mut out = String::with_capacity(rdfxml_capacity(classes));
    out.push_str(RDFXML_HEADER);
    for_each_class(classes, branching, |i, parents| {
        out.push_str(RDFXML_CLASS_OPEN);
        push_usize(&mut out, i);
        out.push_str("\">\n");
        for p in parents.iter().flatten() {
            out.push_str(RDFXML_SUBCLASS_OPEN);
            push_usize(&mut out, *p);
            out.push_str("\"/>\n");
        }
        out.push_str(RDFXML_LABEL_OPEN);
        push_usize(&mut out, i);
        out.push_str("</rdfs:label>\n  </owl:Class>\n");
    });
    out.push_str("</rdf:RDF>\n");
    out
}

/// The same tree as [`tree_rdfxml`], as Turtle.
pub fn tree_turtle(classes: usize, branching: usize) -> String {
    let mut out = String::with_capacity(turtle_capacity(classes));
    out.push_str(TURTLE_HEADER);
    for_each_class(classes, branching, |i, parents| {
        out.push_str(":C");
        push_usize(&mut out, i);
        out.push_str(" a owl:Class");
        // One predicate per parent (not a comma list) so both formats carry
        // one `rdfs:subClassOf` per edge and can be counted the same way.
        for p in parents.iter().flatten() {
            out.push_str(" ; rdfs:subClassOf :C");
            push_usize(&mut out, *p);
        }
        out.push_str(" ; rdfs:label \"class ");
        push_usize(&mut out, i);
        out.push_str("\" .\n");
    });
    out
}

const RDFXML_HEADER: &str = concat!(
    "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n",
    "<rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\"\n",
    "         xmlns:rdfs=\"http://www.w3.org/2000/01/rdf-schema#\"\n",
    "         xmlns:owl=\"http://www.w3.org/2002/07/owl#\">\n",
    "  <owl:Ontology rdf:about=\"http://example.org/gen\"/>\n",
);
const RDFXML_CLASS_OPEN: &str = "  <owl:Class rdf:about=\"http://example.org/gen#C";
const RDFXML_SUBCLASS_OPEN: &str = "    <rdfs:subClassOf rdf:resource=\"http://example.org/gen#C";
const RDFXML_LABEL_OPEN: &str = "    <rdfs:label>class ";

const TURTLE_HEADER: &str = concat!(
    "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n",
    "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n",
    "@prefix : <http://example.org/gen#> .\n",
    "\n",
    "<http://example.org/gen> a owl:Ontology .\n",
);

/// Decimal digits of the largest index below `classes`.
fn index_digits(classes: usize) -> usize {
    let mut n = classes.saturating_sub(1);
    let mut digits = 1;
    while n >= 10 {
        n /= 10;
        digits += 1;
    }
    digits
}

/// Classes that get a second parent, counted generously (every 50th index).
fn second_parents_bound(classes: usize) -> usize {
    classes / 50 + 1
}

/// An upper bound on the length of [`tree_rdfxml`]'s output.
fn rdfxml_capacity(classes: usize) -> usize {
    let d = index_digits(classes);
    let class = RDFXML_CLASS_OPEN.len()
        + d
        + "\">\n".len()
        + RDFXML_LABEL_OPEN.len()
        + d
        + "</rdfs:label>\n  </owl:Class>\n".len();
    let edge = RDFXML_SUBCLASS_OPEN.len() + d + "\"/>\n".len();
    RDFXML_HEADER.len()
        + "</rdf:RDF>\n".len()
        + classes * (class + edge)
        + second_parents_bound(classes) * edge
}

/// An upper bound on the length of [`tree_turtle`]'s output.
fn turtle_capacity(classes: usize) -> usize {
    let d = index_digits(classes);
    let class =
        ":C".len() + d + " a owl:Class".len() + " ; rdfs:label \"class ".len() + d + "\" .\n".len();
    let edge = " ; rdfs:subClassOf :C".len() + d;
    TURTLE_HEADER.len() + classes * (class + edge) + second_parents_bound(classes) * edge
}

/// Calls `f(i, [first parent, second parent])` for every class in index
/// order; the single source of the shape both syntaxes write.
fn for_each_class(classes: usize, branching: usize, mut f: impl FnMut(usize, [Option<usize>; 2])) {
    let b = branching.max(1);
    // The level holding the current first parent, as [start, start + width).
    // First parents never decrease with i, so the level only moves forward.
    let (mut start, mut width) = (0usize, 1usize);
    for i in 0..classes {
        if i == 0 {
            f(0, [None, None]);
            continue;
        }
        let p = (i - 1) / b;
        while p >= start + width {
            start += width;
            width = width.saturating_mul(b);
        }
        let second = (i % 50 == 0 && i > b && width > 1).then(|| {
            // A rotation in 1..width never lands back on p.
            let shift = 1 + (i / 50) % (width - 1);
            start + (p - start + shift) % width
        });
        f(i, [Some(p), second]);
    }
}

/// Appends the decimal digits of `n` without going through `fmt`.
fn push_usize(out: &mut String, mut n: usize) {
    let mut buf = [0u8; 20];
    let mut pos = buf.len();
    loop {
        pos -= 1;
        // n % 10 < 10, so the cast cannot truncate.
        buf[pos] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    for &digit in &buf[pos..] {
        out.push(char::from(digit));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ontology::{Format, Limits, Taxonomy, load};

    fn shape(classes: usize, branching: usize) -> Vec<[Option<usize>; 2]> {
        let mut v = Vec::new();
        for_each_class(classes, branching, |i, parents| {
            assert_eq!(i, v.len());
            v.push(parents);
        });
        v
    }

    /// Depth as the taxonomy defines it (owl:Thing = 1), by walking first parents.
    fn tree_depth(parents: &[[Option<usize>; 2]], mut i: usize) -> u32 {
        let mut d = 2;
        while let Some(p) = parents[i][0] {
            i = p;
            d += 1;
        }
        d
    }

    #[test]
    fn small_outputs_have_one_subclass_of_per_edge() {
        // 20 classes: 19 tree edges, no class reaches index 50.
        let xml = tree_rdfxml(20, 3);
        let ttl = tree_turtle(20, 3);
        assert_eq!(xml.matches("rdfs:subClassOf").count(), 19);
        assert_eq!(ttl.matches("rdfs:subClassOf").count(), 19);
        assert_eq!(xml.matches("<owl:Class ").count(), 20);
        assert_eq!(ttl.matches(" a owl:Class").count(), 20);
        assert!(xml.contains("rdf:about=\"http://example.org/gen#C19\""));
        assert!(xml.contains("<rdfs:label>class 19</rdfs:label>"));
        assert!(xml.contains(
            "<owl:Class rdf:about=\"http://example.org/gen#C4\">\n    \
             <rdfs:subClassOf rdf:resource=\"http://example.org/gen#C1\"/>"
        ));
        assert!(ttl.contains(":C4 a owl:Class ; rdfs:subClassOf :C1 ; rdfs:label \"class 4\" ."));

        // 101 classes: 100 tree edges plus second parents for C50 and C100.
        assert_eq!(tree_rdfxml(101, 3).matches("rdfs:subClassOf").count(), 102);
        assert_eq!(tree_turtle(101, 3).matches("rdfs:subClassOf").count(), 102);
    }

    #[test]
    fn second_parents_are_earlier_distinct_and_on_the_first_parents_level() {
        for (classes, branching) in [
            (5000, 2),
            (5000, 3),
            (5000, 10),
            (5000, 49),
            (5000, 50),
            (3000, 1000),
        ] {
            let s = shape(classes, branching);
            let mut seconds = 0;
            for (i, &[first, second]) in s.iter().enumerate() {
                assert_eq!(first, (i > 0).then(|| (i - 1) / branching));
                let expect_second = i % 50 == 0 && i > branching;
                assert_eq!(second.is_some(), expect_second, "C{i}, b={branching}");
                if let (Some(p), Some(q)) = (first, second) {
                    seconds += 1;
                    assert!(q < i && q != p, "C{i}: parents {p} and {q}");
                    assert_eq!(tree_depth(&s, p), tree_depth(&s, q), "C{i}");
                }
            }
            assert!(seconds > 0, "b={branching}");
        }
    }

    #[test]
    fn chains_and_degenerate_arguments() {
        // A chain has one class per level, so there is no other class to pick.
        let s = shape(200, 1);
        assert!(s.iter().all(|ps| ps[1].is_none()));
        assert_eq!(tree_depth(&s, 199), 201);
        assert_eq!(tree_rdfxml(30, 0), tree_rdfxml(30, 1));
        assert_eq!(tree_rdfxml(0, 5).matches("<owl:Class ").count(), 0);
        assert_eq!(tree_turtle(1, 5).matches("rdfs:subClassOf").count(), 0);
    }

    #[test]
    fn capacity_bounds_hold_and_are_tight() {
        for classes in [0, 1, 9, 10, 11, 99, 100, 101, 1000, 12_345] {
            for branching in [1, 2, 10] {
                let xml = tree_rdfxml(classes, branching);
                let ttl = tree_turtle(classes, branching);
                assert!(
                    xml.len() <= rdfxml_capacity(classes),
                    "{classes}/{branching}"
                );
                assert!(
                    ttl.len() <= turtle_capacity(classes),
                    "{classes}/{branching}"
                );
                if classes >= 1000 {
                    assert!(rdfxml_capacity(classes) < xml.len() * 11 / 10);
                    assert!(turtle_capacity(classes) < ttl.len() * 11 / 10);
                }
            }
        }
    }

    #[test]
    fn digits() {
        let mut s = String::new();
        for n in [0, 7, 10, 1_234_567, usize::MAX] {
            s.clear();
            push_usize(&mut s, n);
            assert_eq!(s, n.to_string());
        }
    }

    fn loaded(text: &str, format: Format) -> Taxonomy {
        let loaded =
            load(text.as_bytes(), format, &Limits::default()).expect("generated ontology loads");
        assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
        loaded.taxonomy
    }

    #[test]
    fn both_syntaxes_load_to_the_same_taxonomy() {
        let xml = loaded(&tree_rdfxml(1000, 10), Format::RdfXml);
        let ttl = loaded(&tree_turtle(1000, 10), Format::Turtle);
        assert_eq!(xml.stats(), ttl.stats());
        let stats = xml.stats();
        assert_eq!(stats.classes, 1001, "owl:Thing included");
        // 999 tree edges and second parents for C50, C100, ..., C950.
        assert_eq!(stats.subclass_edges, 999 + 19);
        assert_eq!(stats.multi_parent_classes, 19);
        // Levels: C0 | C1..=C10 | C11..=C110 | C111..=C999.
        assert_eq!(stats.max_depth, 5);
        for t in [&xml, &ttl] {
            for (name, depth, parents) in [
                ("C0", 2, 1),
                ("C10", 3, 1),
                ("C11", 4, 1),
                ("C50", 4, 2),
                ("C110", 4, 1),
                ("C999", 5, 1),
            ] {
                let c = t.lookup(name).expect("generated class");
                assert_eq!(t.depth(c), depth, "{name}");
                assert_eq!(t.parents(c).len(), parents, "{name}");
                assert_eq!(t.label(c), Some(format!("class {}", &name[1..]).as_str()));
            }
            let c0 = t.lookup("C0").expect("C0");
            assert_eq!(t.parents(c0), &[t.root()]);
            assert_eq!(t.iri(c0), "http://example.org/gen#C0");
        }
    }
}

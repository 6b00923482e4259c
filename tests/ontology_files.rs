//! Loading real third-party ontologies from `../shared/ontologies/` (skipped
//! when that folder is absent), and the error cases of `load` end to end.
//!
//! The expected figures were measured with an independent RDF/XML walker
//! (Python's expat, which expands the internal DTD) and cross-checked with
//! grep on the files; see the comments on each assertion.

use std::path::Path;
use std::time::Instant;

use suitgraph::ontology::{ClassId, Format, Limits, Loaded, OntologyError, Taxonomy, load};

const SHARED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/ontologies");
const OWL_THING: &str = "http://www.w3.org/2002/07/owl#Thing";

/// The file's bytes, or `None` (after saying so) when the shared folder is absent.
fn shared(file: &str) -> Option<Vec<u8>> {
    if !Path::new(SHARED).is_dir() {
        eprintln!("skipping: ../shared/ontologies not found");
        return None;
    }
    let path = Path::new(SHARED).join(file);
    match std::fs::read(&path) {
        Ok(bytes) => Some(bytes),
        Err(e) => panic!(
            "{} is in the shared folder's README but unreadable: {e}",
            path.display()
        ),
    }
}

fn load_shared(file: &str) -> Option<Loaded> {
    let bytes = shared(file)?;
    let format = Format::from_path(Path::new(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    let started = Instant::now();
    let loaded = load(&bytes, format, &Limits::default())
        .unwrap_or_else(|e| panic!("{file} should load: {e}"));
    eprintln!(
        "{file}: {} bytes loaded in {:?}",
        bytes.len(),
        started.elapsed()
    );
    Some(loaded)
}

fn id(t: &Taxonomy, name: &str) -> ClassId {
    t.lookup(name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn parent_names(t: &Taxonomy, name: &str) -> Vec<String> {
    let mut names: Vec<String> = t
        .parents(id(t, name))
        .iter()
        .map(|&p| t.name(p).to_string())
        .collect();
    names.sort();
    names
}

fn assert_no_blank_classes(t: &Taxonomy) {
    for c in t.classes() {
        let iri = t.iri(c);
        assert!(
            iri.starts_with("http://") || iri.starts_with("https://"),
            "class {iri} is not a named IRI"
        );
        assert!(!iri.starts_with("_:"), "blank node {iri} became a class");
    }
}

#[test]
fn apartment_loads_with_the_papers_hierarchy() {
    let Some(loaded) = load_shared("apartment-2021-02.owl") else {
        return;
    };
    let t = &loaded.taxonomy;
    assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);

    // 178 distinct `<owl:Class rdf:about=...>` at the top level (grep), every
    // named superclass among them; owl:Thing is named too (an
    // rdf:Description of it), giving 179 with the root.
    assert_eq!(t.len(), 179);
    assert_eq!(t.iri(t.root()), OWL_THING);

    assert_eq!(parent_names(t, "Apple"), ["Fruit"]);
    assert_eq!(parent_names(t, "Fruit"), ["Food"]);
    assert_eq!(parent_names(t, "Food"), ["Object"]);
    assert_eq!(parent_names(t, "Object"), ["Thing"]);
    assert_eq!(t.parents(id(t, "Object")), &[t.root()]);
    assert_eq!(t.depth(t.root()), 1);
    assert_eq!(t.depth(id(t, "Object")), 2);
    assert_eq!(t.depth(id(t, "Food")), 3);
    assert_eq!(t.depth(id(t, "Fruit")), 4);
    assert_eq!(t.depth(id(t, "Apple")), 5);

    let children = |parent: &str, kids: &[&str]| {
        let p = id(t, parent);
        for k in kids {
            assert!(
                t.children(p).contains(&id(t, k)),
                "{k} should be a child of {parent}"
            );
            assert_eq!(parent_names(t, k), [parent], "{k}");
        }
    };
    children(
        "FoodContainer",
        &[
            "SugarBox",
            "ChipsCan",
            "CrackerBox",
            "TomatoCan",
            "MustardContainer",
            "Pitcher",
        ],
    );
    children("Drinkware", &["Mug", "WineGlass"]);
    children("Ball", &["TennisBall", "Baseball", "Racquetball"]);

    assert_eq!(
        parent_names(t, "Cupboard"),
        ["Furniture", "ObjectContainer"]
    );
    assert_eq!(parent_names(t, "Drawer"), ["Furniture", "ObjectContainer"]);
    assert_eq!(parent_names(t, "Table"), ["Furniture", "Plane"]);
    let multi: Vec<&str> = t
        .classes()
        .filter(|&c| t.parents(c).len() > 1)
        .map(|c| t.name(c))
        .collect();
    assert_eq!(multi.len(), 3, "{multi:?}");

    let stats = t.stats();
    assert_eq!(stats.multi_parent_classes, 3);
    // 182 named subClassOf edges, 6 of them to owl:Thing (not counted).
    assert_eq!(stats.subclass_edges, 176);
    assert_eq!(stats.max_depth, 5);

    // The restriction superclasses (e.g. on Fruit's siblings) stay out.
    assert_no_blank_classes(t);
    assert!(t.lookup("Restriction").is_err());
    assert!(t.lookup("AllDisjointClasses").is_err());
}

#[test]
fn knowrob_loads_as_a_dag() {
    let Some(loaded) = load_shared("knowrob.owl") else {
        return;
    };
    let t = &loaded.taxonomy;
    assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);

    // 951 distinct top-level `<owl:Class rdf:about=...>` (grep), one of them
    // owl:Thing itself; no named superclass is declared elsewhere.
    assert_eq!(t.len(), 951);
    let stats = t.stats();
    assert_eq!(stats.classes, 951);
    assert_eq!(stats.multi_parent_classes, 157);
    // 1118 named subClassOf edges, 5 of them to owl:Thing.
    assert_eq!(stats.subclass_edges, 1113);
    // The README's "depth up to 17" counts nodes on the longest path with
    // the root as 1, as we do: 16 edges from owl:Thing down to
    // WashingDishesByMachine.
    assert_eq!(stats.max_depth, 17);
    let deepest = id(t, "WashingDishesByMachine");
    assert_eq!(t.depth(deepest), 17);
    assert_eq!(parent_names(t, "WashingDishesByMachine"), ["WashingDishes"]);

    // Facts read off the file: Refrigerator has three named superclasses
    // and an owl:Restriction (dropped); DrinkingMug < Cup < DrinkingVessel.
    assert_eq!(
        parent_names(t, "Refrigerator"),
        [
            "Box-Container",
            "ElectricalHouseholdAppliance",
            "RefrigeratedStorageDevice"
        ]
    );
    assert_eq!(parent_names(t, "DrinkingMug"), ["Cup"]);
    assert_eq!(parent_names(t, "Cup"), ["DrinkingVessel"]);
    assert_eq!(t.depth(id(t, "Cup")), 11);
    assert!(t.is_ancestor(id(t, "DrinkingVessel"), id(t, "DrinkingMug")));
    assert_eq!(
        parent_names(t, "Bread"),
        ["Baked", "CerealFood", "FingerFood"]
    );

    assert_no_blank_classes(t);
}

fn rdfxml(body: &str) -> String {
    format!(
        "<?xml version=\"1.0\"?>\n\
         <rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\"\n\
         \x20        xmlns:rdfs=\"http://www.w3.org/2000/01/rdf-schema#\"\n\
         \x20        xmlns:owl=\"http://www.w3.org/2002/07/owl#\">\n{body}\n</rdf:RDF>\n"
    )
}

#[test]
fn billion_laughs_is_refused_not_expanded() {
    // Ten levels of ten references: 3 * 10^9 bytes if expanded, which made
    // oxrdfxml abort the process.
    let mut dtd = String::from("<!ENTITY lol \"lol\">\n");
    for i in 1..=9 {
        let prev = if i == 1 {
            "lol".to_string()
        } else {
            format!("lol{}", i - 1)
        };
        dtd.push_str(&format!(
            "<!ENTITY lol{i} \"{}\">\n",
            format!("&{prev};").repeat(10)
        ));
    }
    let text = format!(
        "<?xml version=\"1.0\"?>\n<!DOCTYPE rdf:RDF [\n{dtd}]>\n{}",
        rdfxml("<owl:Class rdf:about=\"http://e/&lol9;\"/>")
            .trim_start_matches("<?xml version=\"1.0\"?>\n")
    );
    let started = Instant::now();
    match load(text.as_bytes(), Format::RdfXml, &Limits::default()) {
        Err(OntologyError::UnsafeDtd(m)) => assert!(m.contains("more than the limit"), "{m}"),
        other => panic!("expected UnsafeDtd, got {other:?}"),
    }
    assert!(started.elapsed().as_secs() < 2);
}

#[test]
fn malformed_cyclic_and_empty_documents() {
    let limits = Limits::default();

    // Line 7 holds the mismatched end tag.
    let malformed =
        rdfxml("<owl:Class rdf:about=\"http://e/A\">\n  <rdfs:label>A</rdfs:label>\n</owl:Thing>");
    match load(malformed.as_bytes(), Format::RdfXml, &limits) {
        Err(e @ OntologyError::Syntax { .. }) => {
            let OntologyError::Syntax {
                format,
                line,
                message,
                ..
            } = &e
            else {
                unreachable!()
            };
            assert_eq!(*format, "RDF/XML");
            assert_eq!(*line, Some(7), "{e}");
            assert!(!message.is_empty());
            assert!(e.to_string().contains("at line 7"), "{e}");
        }
        other => panic!("expected a syntax error, got {other:?}"),
    }

    let ttl = "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
               @prefix : <http://e/> .\n\
               :A a owl:Class .\n\
               :B a owl:Class ; ; ] .\n";
    match load(ttl.as_bytes(), Format::Turtle, &limits) {
        Err(OntologyError::Syntax {
            format: "Turtle",
            line: Some(4),
            column: Some(c),
            message,
        }) => {
            assert!(c > 1, "column {c}: {message}");
        }
        other => panic!("expected a syntax error on line 4, got {other:?}"),
    }

    let cyclic = rdfxml(
        "<owl:Class rdf:about=\"http://e/A\"><rdfs:subClassOf rdf:resource=\"http://e/B\"/></owl:Class>\n\
         <owl:Class rdf:about=\"http://e/B\"><rdfs:subClassOf rdf:resource=\"http://e/A\"/></owl:Class>",
    );
    match load(cyclic.as_bytes(), Format::RdfXml, &limits) {
        Err(OntologyError::Cycle { classes }) => {
            assert!(classes.contains(&"http://e/A".to_string()), "{classes:?}");
            assert!(classes.contains(&"http://e/B".to_string()), "{classes:?}");
        }
        other => panic!("expected a cycle, got {other:?}"),
    }

    let empty = rdfxml(
        "<owl:ObjectProperty rdf:about=\"http://e/p\"/>\n\
         <owl:Class><owl:unionOf rdf:parseType=\"Collection\"/></owl:Class>",
    );
    assert_eq!(
        load(empty.as_bytes(), Format::RdfXml, &limits).err(),
        Some(OntologyError::NoClasses)
    );
}

/// A generated ontology of a million classes loads, in the plain form the
/// generator writes and in Protege's entity-based form (which makes the DTD
/// guard scan every reference). Its speed is measured by `cargo bench`, not
/// here: `cargo test --release --test ontology_files -- --ignored`.
#[test]
#[ignore = "slow in debug builds; run with --release -- --ignored"]
fn a_million_classes_load() {
    let plain = suitgraph::ontology::generate::tree_rdfxml(1_000_000, 10);
    let entities = plain.replace("http://example.org/gen#", "&gen;").replacen(
        "<rdf:RDF",
        "<!DOCTYPE rdf:RDF [\n  <!ENTITY gen \"http://example.org/gen#\" >\n]>\n<rdf:RDF",
        1,
    );
    for (what, text) in [("plain", &plain), ("entities", &entities)] {
        let started = Instant::now();
        let loaded = load(text.as_bytes(), Format::RdfXml, &Limits::default())
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        let elapsed = started.elapsed().as_secs_f64();
        eprintln!("{what}: {} bytes, loaded in {elapsed:.2} s", text.len());
        assert_eq!(loaded.taxonomy.len(), 1_000_001);
    }
}

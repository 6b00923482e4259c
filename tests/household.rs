//! The project's own household ontology reproduces the object clusters of the
//! paper's experiments (Table II, row |C_o|).

// clippy's allow-expect-in-tests covers #[test] functions only, not the
// shared loader below; a failed load should stop the test loudly.
#![allow(clippy::expect_used)]

use suitgraph::ontology::{ClassId, ClassSet, Format, Limits, Relation, Taxonomy, load};

const HOUSEHOLD: &[u8] = include_bytes!("../ontologies/household.owl");
const NS: &str = "https://suitgraph.dev/ontologies/household#";

/// Objects with learned execution models in the experiments.
const TRAINING: [&str; 5] = ["Apple", "ChipsCan", "SugarBox", "Mug", "TennisBall"];

/// Test objects in the column order of Table II, with the paper's |C_o| and
/// the training objects their clusters must consist of.
const TEST_OBJECTS: [(&str, usize, &[&str]); 10] = [
    ("Banana", 1, &["Apple"]),
    ("Orange", 1, &["Apple"]),
    ("Strawberry", 1, &["Apple"]),
    ("CrackerBox", 2, &["ChipsCan", "SugarBox"]),
    ("TomatoCan", 2, &["ChipsCan", "SugarBox"]),
    ("MustardContainer", 2, &["ChipsCan", "SugarBox"]),
    ("Pitcher", 2, &["ChipsCan", "SugarBox"]),
    ("WineGlass", 1, &["Mug"]),
    ("Baseball", 1, &["TennisBall"]),
    ("Racquetball", 1, &["TennisBall"]),
];

fn household() -> Taxonomy {
    let loaded = load(HOUSEHOLD, Format::RdfXml, &Limits::default()).expect("household.owl loads");
    assert!(
        loaded.warnings.is_empty(),
        "warnings: {:?}",
        loaded.warnings
    );
    loaded.taxonomy
}

fn class(t: &Taxonomy, name: &str) -> ClassId {
    t.lookup(name)
        .unwrap_or_else(|e| panic!("{name} does not resolve: {e}"))
}

#[test]
fn all_ycb_classes_resolve_by_local_name() {
    let t = household();
    for (name, _, _) in TEST_OBJECTS {
        assert_eq!(t.iri(class(&t, name)), format!("{NS}{name}"));
    }
    for name in TRAINING {
        assert_eq!(t.iri(class(&t, name)), format!("{NS}{name}"));
    }
}

#[test]
fn cluster_sizes_match_table_ii() {
    let t = household();
    let models = ClassSet::new(TRAINING.map(|n| class(&t, n)));
    let sizes: Vec<usize> = TEST_OBJECTS
        .iter()
        .map(|(o, _, _)| t.cluster(class(&t, o), &models).len())
        .collect();
    assert_eq!(sizes, [1, 1, 1, 2, 2, 2, 2, 1, 1, 1]);
    let expected: Vec<usize> = TEST_OBJECTS.iter().map(|(_, n, _)| *n).collect();
    assert_eq!(sizes, expected);
}

#[test]
fn cluster_members_are_the_sibling_training_objects() {
    let t = household();
    let models = ClassSet::new(TRAINING.map(|n| class(&t, n)));
    for (o, _, members) in TEST_OBJECTS {
        let cluster = t.cluster(class(&t, o), &models);
        let mut got: Vec<&str> = cluster.iter().map(|m| t.name(m.class)).collect();
        got.sort_unstable();
        assert_eq!(got, members, "cluster of {o}");
        for m in &cluster {
            assert_eq!(
                m.relation,
                Relation::Sibling,
                "{} in the cluster of {o}",
                t.name(m.class)
            );
            assert!(m.similarity > 0.0 && m.similarity < 1.0, "{m:?}");
        }
    }
}

#[test]
fn hierarchy_follows_the_paper() {
    let t = household();
    let parent_names = |name: &str| -> Vec<&str> {
        t.parents(class(&t, name))
            .iter()
            .map(|&p| t.name(p))
            .collect()
    };
    for (parent, children) in [
        ("Fruit", &["Apple", "Banana", "Orange", "Strawberry"][..]),
        (
            "FoodContainer",
            &[
                "ChipsCan",
                "SugarBox",
                "CrackerBox",
                "TomatoCan",
                "MustardContainer",
                "Pitcher",
            ],
        ),
        ("Drinkware", &["Mug", "WineGlass"]),
        ("Ball", &["TennisBall", "Baseball", "Racquetball"]),
    ] {
        for child in children {
            assert_eq!(parent_names(child), [parent], "parents of {child}");
        }
    }
    for (child, parent) in [
        ("Fruit", "Food"),
        ("Food", "Object"),
        ("FoodContainer", "Object"),
        ("Drinkware", "DrinkContainer"),
        ("DrinkContainer", "Object"),
        ("Ball", "Toy"),
        ("Toy", "Object"),
    ] {
        assert_eq!(parent_names(child), [parent], "parents of {child}");
    }
    assert_eq!(t.parents(class(&t, "Object")), &[t.root()]);
    // Same depths as in the paper's ontology, so Wu-Palmer values agree too.
    for (name, depth) in [
        ("Banana", 5),
        ("CrackerBox", 4),
        ("WineGlass", 5),
        ("Baseball", 5),
    ] {
        assert_eq!(t.depth(class(&t, name)), depth, "depth of {name}");
    }
    let stats = t.stats();
    assert!(stats.classes > 60, "{stats:?}");
    assert!(stats.multi_parent_classes > 0, "{stats:?}");
}

#[test]
fn every_class_has_a_label() {
    let t = household();
    for c in t.classes().filter(|&c| c != t.root()) {
        let label = t.label(c);
        assert!(
            label.is_some_and(|l| !l.trim().is_empty()),
            "{} has no label",
            t.iri(c)
        );
        assert!(
            t.iri(c).starts_with(NS),
            "{} is outside the namespace",
            t.iri(c)
        );
    }
    assert_eq!(t.label(class(&t, "WineGlass")), Some("wine glass"));
}

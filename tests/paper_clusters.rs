//! The paper's Table II |C_o| row comes out of its own ontology
//! (`../shared/ontologies/apartment-2021-02.owl`; skipped when absent).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use suitgraph::ontology::{self, ClassSet, Format, Limits, Relation};

#[test]
fn table_ii_cluster_sizes_on_the_apartment_ontology() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/ontologies/apartment-2021-02.owl"
    );
    let Ok(bytes) = std::fs::read(path) else {
        eprintln!("skipping: ../shared/ontologies/apartment-2021-02.owl not found");
        return;
    };
    let t = ontology::load(&bytes, Format::RdfXml, &Limits::default())
        .unwrap()
        .taxonomy;
    let models = ClassSet::new(
        ["Apple", "ChipsCan", "SugarBox", "Mug", "TennisBall"].map(|n| t.lookup(n).unwrap()),
    );
    let objects = [
        "Banana",
        "Orange",
        "Strawberry",
        "CrackerBox",
        "TomatoCan",
        "MustardContainer",
        "Pitcher",
        "WineGlass",
        "Baseball",
        "Racquetball",
    ];
    let sizes: Vec<usize> = objects
        .iter()
        .map(|o| t.cluster(t.lookup(o).unwrap(), &models).len())
        .collect();
    assert_eq!(sizes, [1, 1, 1, 2, 2, 2, 2, 1, 1, 1]);
    // Siblings share a parent, so similarity is 2*D/(2*(D+1)) for all of them.
    let c = t.cluster(t.lookup("TomatoCan").unwrap(), &models);
    assert!(c.iter().all(|m| m.relation == Relation::Sibling));
    assert_eq!(
        c[0].similarity, c[1].similarity,
        "the paper: equally similar to the tomato can"
    );
}

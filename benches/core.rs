//! Benchmarks of the pure core: ontology loading, cluster + similarity
//! queries, and one full selection step (paper Eq. 1 with |B| = 100).
//!
//! Run with `cargo bench --bench core`; the shared third-party ontologies
//! are included when `../shared/ontologies/` exists.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

use suitgraph::catalog::{ActiveOntology, Catalog};
use suitgraph::ontology::{self, ClassId, ClassSet, Format, Limits, OntologyError, generate};
use suitgraph::store::{ModelRecord, OntologyRecord};
use suitgraph::suitability::{
    self, BetaParams, Candidate, Counts, Hyperparameters, SuitabilityState,
};

fn shared(name: &str) -> Option<Vec<u8>> {
    let path = format!("{}/../shared/ontologies/{name}", env!("CARGO_MANIFEST_DIR"));
    match std::fs::read(&path) {
        Ok(b) => Some(b),
        Err(_) => {
            eprintln!("skipping {name}: {path} not found");
            None
        }
    }
}

fn load(c: &mut Criterion) {
    let mut g = c.benchmark_group("load");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    for name in ["apartment-2021-02.owl", "knowrob.owl"] {
        if let Some(bytes) = shared(name) {
            g.bench_function(name, |b| {
                b.iter(|| {
                    ontology::load(black_box(&bytes), Format::RdfXml, &Limits::default()).unwrap()
                })
            });
        }
    }
    let household = include_bytes!("../ontologies/household.owl");
    g.bench_function("household.owl", |b| {
        b.iter(|| ontology::load(black_box(household), Format::RdfXml, &Limits::default()).unwrap())
    });
    for n in [10_000usize, 100_000, 1_000_000] {
        let doc = generate::tree_rdfxml(n, 10);
        if n == 1_000_000 {
            g.measurement_time(Duration::from_secs(40));
        }
        g.bench_with_input(BenchmarkId::new("generated_rdfxml", n), &doc, |b, doc| {
            b.iter(|| {
                ontology::load(
                    black_box(doc.as_bytes()),
                    Format::RdfXml,
                    &Limits::default(),
                )
                .unwrap()
            })
        });
    }
    g.finish();
}

/// Every 997th class of the taxonomy "has a model": ~1000 modelled classes
/// on the 1M ontology, so clusters are small but the set is realistic.
fn cluster(c: &mut Criterion) {
    let doc = generate::tree_rdfxml(1_000_000, 10);
    let t = ontology::load(doc.as_bytes(), Format::RdfXml, &Limits::default())
        .unwrap()
        .taxonomy;
    let modelled: Vec<ClassId> = t.classes().step_by(997).collect();
    let dense = ClassSet::new(t.classes().step_by(3));
    let set = ClassSet::new(modelled);
    let queries: Vec<ClassId> = t.classes().skip(1).step_by(7919).take(64).collect();
    let mut g = c.benchmark_group("cluster_1m");
    let mut out = Vec::new();
    g.bench_function("sparse_models", |b| {
        let mut i = 0;
        b.iter(|| {
            let o = queries[i % queries.len()];
            i += 1;
            t.cluster_into(black_box(o), &set, &mut out);
            black_box(out.len())
        })
    });
    g.bench_function("dense_models", |b| {
        let mut i = 0;
        b.iter(|| {
            let o = queries[i % queries.len()];
            i += 1;
            t.cluster_into(black_box(o), &dense, &mut out);
            black_box(out.len())
        })
    });
    g.bench_function("similarity", |b| {
        let mut i = 0;
        b.iter(|| {
            let (x, y) = (queries[i % 64], queries[(i * 7 + 3) % 64]);
            i += 1;
            black_box(t.similarity(x, y))
        })
    });
    g.finish();
}

/// A chain of a million classes would need 5e11 ancestor entries: it must
/// be refused, and quickly (the budget stops it a few thousand classes in).
fn hostile(c: &mut Criterion) {
    let mut g = c.benchmark_group("hostile");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    let chain = generate::tree_turtle(1_000_000, 1);
    g.bench_function("chain_1m_refused", |b| {
        b.iter(|| {
            let r = ontology::load(
                black_box(chain.as_bytes()),
                Format::Turtle,
                &Limits::default(),
            );
            assert!(matches!(
                r,
                Err(OntologyError::TooManyAncestorEntries { .. })
            ));
        })
    });
    g.finish();
}

fn model(id: i64, action: &str, iri: &str) -> ModelRecord {
    ModelRecord {
        id,
        action: action.to_string(),
        mode: "default".to_string(),
        object_class: iri.to_string(),
        name: format!("model-{id}"),
        parameters: serde_json::Value::Null,
        uri: None,
        training_executions: 0,
        training_successes: 0,
        promoted_from: None,
        lineage: id,
        created_at: String::new(),
        retired_at: None,
    }
}

/// On the 1M-class ontology: registering one model (incremental catalog
/// update vs. the full rebuild it replaced) and resolving unknown names.
fn catalog_and_lookup(c: &mut Criterion) {
    let doc = generate::tree_rdfxml(1_000_000, 10);
    let t = ontology::load(doc.as_bytes(), Format::RdfXml, &Limits::default())
        .unwrap()
        .taxonomy;
    drop(doc);
    // 1,000 models in the group that changes, 10,000 more in 10 others.
    let mut models = Vec::new();
    for (i, cls) in t.classes().skip(1).step_by(997).take(1_000).enumerate() {
        models.push(model(i as i64 + 1, "grasp", t.iri(cls)));
    }
    for (i, cls) in t.classes().skip(2).step_by(97).take(10_000).enumerate() {
        models.push(model(
            10_000 + i as i64,
            &format!("act{}", i % 10),
            t.iri(cls),
        ));
    }
    let new_iri = t.iri(t.classes().nth(500_001).unwrap()).to_string();
    let record = OntologyRecord {
        id: 1,
        sha256: String::new(),
        format: "rdfxml".to_string(),
        classes: 0,
        subclass_edges: 0,
        max_depth: 0,
        multi_parent_classes: 0,
        warnings: Vec::new(),
        active: true,
        created_at: String::new(),
    };
    let active = Arc::new(ActiveOntology {
        record,
        taxonomy: t,
        carried: Default::default(),
    });
    let catalog = Catalog::new(Arc::clone(&active), models.clone(), Vec::new(), Vec::new());
    let mut g = c.benchmark_group("catalog_1m");
    g.bench_function("register_one_model", |b| {
        b.iter(|| catalog.with_model(black_box(model(99_999, "grasp", &new_iri)), None))
    });
    g.sample_size(10);
    g.bench_function("full_rebuild_11k_models", |b| {
        b.iter(|| {
            Catalog::new(
                Arc::clone(&active),
                black_box(models.clone()),
                Vec::new(),
                Vec::new(),
            )
        })
    });
    g.finish();

    let t = &active.taxonomy;
    let mut g = c.benchmark_group("lookup_1m");
    let near_miss = "C12345x";
    let long_near = format!("C{}", "1".repeat(1000));
    let huge = format!("C{}", "x".repeat(60_000));
    for (name, reference) in [
        ("near_miss_with_suggestions", near_miss),
        ("unknown_1000_bytes", long_near.as_str()),
        ("unknown_60kb", huge.as_str()),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| t.lookup(black_box(reference)).unwrap_err())
        });
    }
    g.finish();
}

fn selection(c: &mut Criterion) {
    let hyper = Hyperparameters::default();
    let mut g = c.benchmark_group("selection");
    for n in [2usize, 10, 100] {
        let keys: Vec<String> = (0..n)
            .map(|i| format!("http://example.org/gen#C{i}"))
            .collect();
        let candidates: Vec<Candidate<'_>> = keys
            .iter()
            .enumerate()
            .map(|(i, k)| Candidate {
                key: k,
                similarity: 0.5 + (i % 5) as f64 / 10.0,
                beta: hyper.posterior(Counts::new((i % 7) as u64, (i % 3) as u64)),
                eligible: true,
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let state =
            suitability::select(&SuitabilityState::default(), &candidates, &hyper, &mut rng)
                .unwrap()
                .next;
        g.bench_with_input(
            BenchmarkId::new("candidates", n),
            &candidates,
            |b, cands| {
                b.iter(|| suitability::select(black_box(&state), cands, &hyper, &mut rng).unwrap())
            },
        );
    }
    g.finish();
}

/// The propensity a selection stores (issue 20), beside the selection
/// itself: Thompson's quadrature and `paper`'s normal approximation, on the
/// same clusters as `selection`.
fn propensity(c: &mut Criterion) {
    let hyper = Hyperparameters::default();
    let mut g = c.benchmark_group("propensity");
    for n in [2usize, 3, 10, 40] {
        let keys: Vec<String> = (0..n)
            .map(|i| format!("http://example.org/gen#C{i}"))
            .collect();
        let candidates: Vec<Candidate<'_>> = keys
            .iter()
            .enumerate()
            .map(|(i, k)| Candidate {
                key: k,
                similarity: 0.5 + (i % 5) as f64 / 10.0,
                beta: hyper.posterior(Counts::new((i % 7) as u64, (i % 3) as u64)),
                eligible: true,
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let state = SuitabilityState::default();
        for (name, policy) in [
            ("thompson", suitability::Policy::thompson(0.5).unwrap()),
            ("paper", suitability::Policy::Paper),
        ] {
            g.bench_with_input(BenchmarkId::new(name, n), &candidates, |b, cands| {
                b.iter(|| {
                    suitability::of_choice(policy, black_box(&state), cands, &hyper, 0, &mut rng)
                        .unwrap()
                })
            });
        }
    }
    g.finish();
}

/// The 90% credible interval every candidate carries: typical posteriors,
/// a lopsided one (many successes, no failure) and a huge one.
fn interval(c: &mut Criterion) {
    let mut g = c.benchmark_group("interval");
    for (name, a, b) in [
        ("beta_9_5", 9.0, 5.0),
        ("beta_1e7_2", 1e7, 2.0),
        ("beta_0.5_0.5", 0.5, 0.5),
        ("beta_1e9_1e9", 1e9, 1e9),
    ] {
        let beta = BetaParams::new(a, b).unwrap();
        g.bench_function(name, |bench| bench.iter(|| black_box(&beta).interval(0.9)));
    }
    g.finish();
}

criterion_group!(
    benches,
    load,
    cluster,
    hostile,
    catalog_and_lookup,
    selection,
    propensity,
    interval
);
criterion_main!(benches);

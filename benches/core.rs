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
use suitgraph::ontology::{self, ClassId, ClassSet, Format, Limits, generate};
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

criterion_group!(benches, load, cluster, selection, interval);
criterion_main!(benches);

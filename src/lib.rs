//! suitgraph: a knowledge service that lets robots reuse learned action
//! execution models across object classes, following Mitrevski et al.,
//! "Ontology-Assisted Generalisation of Robot Action Execution Knowledge".
//!
//! Dependencies flow one way: the pure core ([`ontology`], [`suitability`])
//! ← [`store`] (backend-neutral interface; SQLite engine) ← [`service`]
//! (use cases and their transactions) ← [`api`] (HTTP) ← [`app`] and the
//! binary.

/// HTTP resources, one module each; problem+json errors; auth and metrics.
pub mod api;
/// Wires configuration, storage, the catalog and the router into a running server.
pub mod app;
/// The in-memory active taxonomy and model index that requests read.
pub mod catalog;
/// Command-line flags and `SUITGRAPH_*` environment variables.
pub mod config;
/// OWL class taxonomies: parsing, depth, LCS, Wu-Palmer similarity, object clusters.
pub mod ontology;
/// The HTTP/1.1 connection loop with header-read, idle and shutdown deadlines.
pub mod server;
/// The use cases: selection, outcome reports, catalog changes.
pub mod service;
/// Persistence: the storage interface and its SQLite engine, the only SQL.
pub mod store;
/// Beta posteriors, the recursive suitability update, model selection and the two heuristics.
pub mod suitability;
/// Tools outside the service, the HTTP clients among them: `suitgraph load`,
/// `suitgraph simulate` and `suitgraph evaluate`.
pub mod tools;

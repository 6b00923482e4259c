//! HTTP integration tests: each test spawns the real app on a loopback port
//! with a fresh database and talks to it over HTTP: SQLite, or PostgreSQL
//! with `SUITGRAPH_TEST_ENGINE=postgres` and `SUITGRAPH_TEST_POSTGRES`
//! (`.ci/run` runs the suite both ways).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod helpers;
#[path = "../support/pg.rs"]
mod pg;

mod actions;
mod auth;
mod classes;
mod concurrency;
mod contract;
mod dashboards;
mod deadlines;
mod export;
mod heuristics;
mod irimap;
mod models;
mod ontologies;
mod ops;
mod outcomes;
mod paper;
mod policy;
mod propensity;
mod protocol;
mod retry;
mod selections;
mod web;
mod writes;

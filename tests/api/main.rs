//! HTTP integration tests: each test spawns the real app on a loopback port
//! with a fresh SQLite database and talks to it over HTTP.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod helpers;

mod actions;
mod auth;
mod classes;
mod concurrency;
mod contract;
mod dashboards;
mod export;
mod heuristics;
mod models;
mod ontologies;
mod ops;
mod outcomes;
mod paper;
mod policy;
mod protocol;
mod selections;
mod web;
mod writes;

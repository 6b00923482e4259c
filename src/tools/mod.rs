//! Offline tools built on the pure core, outside the service.

/// `suitgraph evaluate`: compares selection policies by simulation.
pub mod evaluate;

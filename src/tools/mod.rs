//! Tools outside the service: the load generator and the fleet simulator
//! drive a service over HTTP; the policy evaluation runs on the pure core
//! (or reads a service over HTTP). Nothing in the service depends on them.

/// `suitgraph evaluate`: compares selection policies by simulation.
pub mod evaluate;
/// A log-bucketed latency histogram.
pub mod histogram;
/// `suitgraph load`: the select + report load generator.
pub mod load;
/// `suitgraph evaluate --from-log`: off-policy evaluation from the log.
pub mod offpolicy;
/// `suitgraph simulate`: the paper's experiment replayed over HTTP.
pub mod simulate;

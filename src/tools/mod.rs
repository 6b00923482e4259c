//! Tools outside the service: the load generator drives a service over HTTP;
//! the policy evaluation runs on the pure core (or reads a service over HTTP).

/// `suitgraph evaluate`: compares selection policies by simulation.
pub mod evaluate;
/// A log-bucketed latency histogram.
pub mod histogram;
/// `suitgraph load`: the select + report load generator.
pub mod load;

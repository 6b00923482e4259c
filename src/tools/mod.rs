//! Tools that drive a service from outside, over HTTP: not part of serving.

/// A log-bucketed latency histogram.
pub mod histogram;
/// `suitgraph load`: the select + report load generator.
pub mod load;

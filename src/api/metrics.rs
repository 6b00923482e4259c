//! Prometheus metrics: requests by route and status, latency histograms,
//! selections by decision and outcomes by result. Routes are recorded by
//! their matched template, never the raw URL, so cardinality stays bounded.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::Response;

use super::SharedState;
use crate::store::WriteStats;

/// Upper bounds (seconds) of the latency histogram buckets.
const BUCKETS: [f64; 12] = [
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 5.0,
];

#[derive(Debug, Default)]
struct Histogram {
    counts: [u64; BUCKETS.len()],
    count: u64,
    sum: f64,
}

#[derive(Debug, Default)]
struct Inner {
    requests: BTreeMap<(String, String, u16), u64>,
    latency: BTreeMap<String, Histogram>,
    selections: BTreeMap<String, u64>,
    outcomes: BTreeMap<bool, u64>,
}

/// Process-wide counters.
#[derive(Debug, Default)]
pub struct Metrics {
    inner: Mutex<Inner>,
}

impl Metrics {
    fn with<R>(&self, f: impl FnOnce(&mut Inner) -> R) -> R {
        match self.inner.lock() {
            Ok(mut g) => f(&mut g),
            Err(p) => f(&mut p.into_inner()),
        }
    }

    pub fn observe_request(&self, method: &str, route: &str, status: u16, seconds: f64) {
        self.with(|m| {
            *m.requests
                .entry((method.to_string(), route.to_string(), status))
                .or_default() += 1;
            let h = m.latency.entry(route.to_string()).or_default();
            for (i, le) in BUCKETS.iter().enumerate() {
                if seconds <= *le {
                    h.counts[i] += 1;
                }
            }
            h.count += 1;
            h.sum += seconds;
        });
    }

    /// Counts a selection by its decision (`own_model`, `generalised`, `none`).
    pub fn observe_selection(&self, decision: &str) {
        self.with(|m| *m.selections.entry(decision.to_string()).or_default() += 1);
    }

    pub fn observe_outcome(&self, success: bool) {
        self.with(|m| *m.outcomes.entry(success).or_default() += 1);
    }

    /// The Prometheus text exposition, with the store's write-path counters.
    pub fn render(&self, writes: &WriteStats) -> String {
        self.with(|m| {
            let mut out = String::new();
            out.push_str("# HELP suitgraph_http_requests_total HTTP requests by method, route and status.\n");
            out.push_str("# TYPE suitgraph_http_requests_total counter\n");
            for ((method, route, status), n) in &m.requests {
                let _ = writeln!(
                    out,
                    "suitgraph_http_requests_total{{method=\"{method}\",route=\"{}\",status=\"{status}\"}} {n}",
                    escape(route)
                );
            }
            out.push_str("# HELP suitgraph_http_request_duration_seconds HTTP request latency by route.\n");
            out.push_str("# TYPE suitgraph_http_request_duration_seconds histogram\n");
            for (route, h) in &m.latency {
                let route = escape(route);
                for (le, n) in BUCKETS.iter().zip(h.counts) {
                    let _ = writeln!(
                        out,
                        "suitgraph_http_request_duration_seconds_bucket{{route=\"{route}\",le=\"{le}\"}} {n}"
                    );
                }
                let _ = writeln!(
                    out,
                    "suitgraph_http_request_duration_seconds_bucket{{route=\"{route}\",le=\"+Inf\"}} {}",
                    h.count
                );
                let _ = writeln!(out, "suitgraph_http_request_duration_seconds_sum{{route=\"{route}\"}} {}", h.sum);
                let _ = writeln!(out, "suitgraph_http_request_duration_seconds_count{{route=\"{route}\"}} {}", h.count);
            }
            out.push_str("# HELP suitgraph_selections_total Model selections by decision.\n");
            out.push_str("# TYPE suitgraph_selections_total counter\n");
            for (decision, n) in &m.selections {
                let _ = writeln!(out, "suitgraph_selections_total{{decision=\"{decision}\"}} {n}");
            }
            out.push_str("# HELP suitgraph_outcomes_total Reported outcomes by result.\n");
            out.push_str("# TYPE suitgraph_outcomes_total counter\n");
            for (success, n) in &m.outcomes {
                let _ = writeln!(out, "suitgraph_outcomes_total{{success=\"{success}\"}} {n}");
            }
            out.push_str("# HELP suitgraph_write_batch_size Write operations committed per transaction.\n");
            out.push_str("# TYPE suitgraph_write_batch_size histogram\n");
            for (le, n) in &writes.batch_sizes {
                let _ = writeln!(out, "suitgraph_write_batch_size_bucket{{le=\"{le}\"}} {n}");
            }
            let _ = writeln!(out, "suitgraph_write_batch_size_bucket{{le=\"+Inf\"}} {}", writes.batches);
            let _ = writeln!(out, "suitgraph_write_batch_size_sum {}", writes.operations);
            let _ = writeln!(out, "suitgraph_write_batch_size_count {}", writes.batches);
            out
        })
    }
}

fn escape(label: &str) -> String {
    label.replace('\\', "\\\\").replace('"', "\\\"")
}

/// Middleware: records every request under its matched route.
pub async fn record(State(state): State<SharedState>, req: Request, next: Next) -> Response {
    let start = Instant::now();
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_string(), |p| p.as_str().to_string());
    let method = req.method().as_str().to_string();
    let response = next.run(req).await;
    state.metrics.observe_request(
        &method,
        &route,
        response.status().as_u16(),
        start.elapsed().as_secs_f64(),
    );
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_counters_and_histograms() {
        let m = Metrics::default();
        m.observe_request("GET", "/v1/classes/{class}", 200, 0.003);
        m.observe_request("GET", "/v1/classes/{class}", 404, 0.0001);
        m.observe_selection("generalised");
        m.observe_outcome(true);
        let writes = WriteStats {
            batch_sizes: vec![(1, 2), (2, 2), (4, 3)],
            batches: 3,
            operations: 7,
        };
        let text = m.render(&writes);
        assert!(text.contains(
            "suitgraph_http_requests_total{method=\"GET\",route=\"/v1/classes/{class}\",status=\"404\"} 1"
        ));
        assert!(text.contains(
            "suitgraph_http_request_duration_seconds_bucket{route=\"/v1/classes/{class}\",le=\"0.005\"} 2"
        ));
        assert!(text.contains(
            "suitgraph_http_request_duration_seconds_bucket{route=\"/v1/classes/{class}\",le=\"0.001\"} 1"
        ));
        assert!(text.contains("suitgraph_selections_total{decision=\"generalised\"} 1"));
        assert!(text.contains("suitgraph_outcomes_total{success=\"true\"} 1"));
        assert!(text.contains("suitgraph_write_batch_size_bucket{le=\"4\"} 3"));
        assert!(text.contains("suitgraph_write_batch_size_sum 7"));
    }
}

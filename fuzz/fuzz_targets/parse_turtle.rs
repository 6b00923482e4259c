//! `load` must return Ok or Err on any bytes, UTF-8 or not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use suitgraph::ontology::{Format, Limits, load};

fuzz_target!(|data: &[u8]| {
    let limits = Limits {
        max_bytes: 1 << 20,
        max_classes: 10_000,
        ..Limits::default()
    };
    let _ = load(data, Format::Turtle, &limits);
});

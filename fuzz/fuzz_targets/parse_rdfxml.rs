//! `load` must return Ok or Err on any bytes: no panic, no abort, and (with
//! the DTD guard) no unbounded entity expansion.
#![no_main]

use libfuzzer_sys::fuzz_target;
use suitgraph::ontology::{Format, Limits, load};

fuzz_target!(|data: &[u8]| {
    // Small limits keep each run fast; the guard's logic is the same.
    let limits = Limits {
        max_bytes: 1 << 20,
        max_classes: 10_000,
        max_entities: 64,
        max_entity_expansion: 1 << 20,
    };
    let _ = load(data, Format::RdfXml, &limits);
});

//! Start-up of the real binary: `--ontology` on a database that already has
//! one says that it is ignored instead of passing in silence.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "support/binary.rs"]
mod binary;

/// The log of `serve` on `db` with `extra` flags, up to its listening line.
fn start_up_log(db: &str, extra: &[&str]) -> Vec<String> {
    let mut command = binary::serve(db);
    command.args(extra);
    binary::start_up_log(command)
}

#[test]
fn ontology_flag_on_a_database_with_one_is_reported_as_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("suitgraph.db").display().to_string();
    let owl = concat!(env!("CARGO_MANIFEST_DIR"), "/ontologies/household.owl");
    let first = start_up_log(&db, &["--ontology", owl]);
    assert!(
        first
            .iter()
            .any(|l| l.contains("loaded the initial ontology")),
        "{first:?}"
    );
    assert!(!first.iter().any(|l| l.contains("is ignored")), "{first:?}");
    let second = start_up_log(&db, &["--ontology", owl]);
    let warning = second
        .iter()
        .find(|l| l.contains("--ontology is ignored"))
        .unwrap_or_else(|| panic!("no warning in {second:?}"));
    assert!(
        warning.contains("WARN") && warning.contains("household.owl"),
        "{warning}"
    );
    // Without the flag there is nothing to warn about.
    let third = start_up_log(&db, &[]);
    assert!(!third.iter().any(|l| l.contains("is ignored")), "{third:?}");
}

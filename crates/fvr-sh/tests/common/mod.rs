//! Helpers shared by the integration tests.
#![allow(dead_code)]

#[allow(unused_imports)]
pub use fvr_testkit::Rng;

/// Path of a committed test vector file.
pub fn data_path(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("data")
        .join(name)
}

/// Non-comment, non-empty lines of a data file, split on whitespace.
pub fn records(name: &str) -> Vec<Vec<String>> {
    let path = data_path(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| l.split_whitespace().map(str::to_string).collect())
        .collect()
}

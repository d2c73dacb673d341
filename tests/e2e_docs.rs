//! Docs that cannot drift: the README's layout table against the workspace, and every
//! subcommand's `--help` against the input formats fvr reads.

mod common;
use common::*;
use std::collections::BTreeSet;
use std::path::Path;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

#[test]
fn the_readme_layout_table_lists_every_crate_and_top_level_folder() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let layout = readme.split("## Layout").nth(1).expect("a Layout section");
    let listed: BTreeSet<String> = layout
        .lines()
        .take_while(|l| !l.starts_with("## "))
        .filter_map(|l| l.strip_prefix("| `")?.split('`').next().map(str::to_string))
        .map(|p| p.trim_end_matches('/').to_string())
        .collect();
    let manifest = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let members: Vec<String> = manifest
        .split("members = [")
        .nth(1)
        .unwrap()
        .split(']')
        .next()
        .unwrap()
        .split('"')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect();
    assert!(members.len() >= 10, "{members:?}");
    for m in &members {
        assert!(
            listed.contains(m),
            "README's layout table lacks the member {m}"
        );
    }
    for dir in ["tests", "tools", "formats", "docs", ".ci"] {
        assert!(root().join(dir).is_dir());
        assert!(listed.contains(dir), "README's layout table lacks {dir}/");
    }
    for p in &listed {
        assert!(
            root().join(p).exists(),
            "README's layout table names {p}, which does not exist"
        );
    }
}

#[test]
fn every_subcommand_that_reads_a_volume_names_every_input_format() {
    let formats = [
        "NRRD",
        ".nhdr",
        "NIfTI-1",
        ".nii.gz",
        "MetaImage",
        ".mhd",
        "DICOM",
        "raw",
        ".fvol",
    ];
    for sub in [
        "render",
        "reference",
        "bench",
        "prepare",
        "ingest",
        "info",
        "view",
    ] {
        let o = run_ok(&[sub, "--help"]);
        let help = String::from_utf8_lossy(&o.stdout);
        for f in formats {
            assert!(
                help.contains(f),
                "`fvr {sub} --help` does not name {f}:\n{help}"
            );
        }
        if matches!(sub, "render" | "info" | "view") {
            assert!(
                help.contains(".fvrs"),
                "`fvr {sub} --help` does not name .fvrs"
            );
        }
    }
}

//! The EXR attribute set and its spec (`formats/exr.md`) cannot drift apart: every name the
//! struct writes is in the spec's table with the same EXR type, and every name in the table
//! is written by some mode or method.

use fvr::{FrameAttributes, GradientOperator, Method, RenderMode, ViewBasis};
use std::collections::{BTreeMap, BTreeSet};

#[test]
fn the_attribute_set_matches_formats_exr_md() {
    let spec =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../formats/exr.md"))
            .unwrap();
    let table: BTreeMap<String, String> = spec
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let name = cells.get(1)?.strip_prefix("`fvr")?.strip_suffix('`')?;
            let ty = cells.get(2)?.trim_matches('`');
            Some((format!("fvr{name}"), ty.to_string()))
        })
        .collect();
    assert!(table.len() >= 15, "{table:?}");
    let basis = ViewBasis::new([1.0, 2.0, 3.0], None).unwrap();
    let modes = [
        RenderMode::Xray,
        RenderMode::DepthCued { a: 1.0, b: 0.1 },
        RenderMode::Contour {
            k: 8,
            lmax: 4,
            window: fvr::ShWindow::None,
        },
        RenderMode::Shaded {
            light: [0.0, 0.0, 1.0],
            lmax: 2,
            window: fvr::ShWindow::None,
        },
    ];
    let methods = [
        Method::Fourier {
            pad: 2.0,
            interp: "es:7".into(),
            deapodization: fvr::Deapodization::Discrete,
            voxel_model: fvr::VoxelModel::Linear,
            period: [90, 72],
        },
        Method::Reference {
            exact: true,
            step: 0.25,
        },
    ];
    let mut written = BTreeSet::new();
    for mode in &modes {
        for method in &methods {
            for frame in [None, Some((3, 8))] {
                let a = FrameAttributes {
                    basis,
                    pixel: 0.5,
                    mode: mode.clone(),
                    gradient: GradientOperator::Sobel,
                    method: method.clone(),
                    frame,
                    extent: [10.0, 20.0, 30.0],
                };
                let attrs = a.to_exr();
                let names: BTreeSet<_> = attrs.iter().map(|(n, _)| n.clone()).collect();
                assert_eq!(names.len(), attrs.len(), "no attribute twice");
                for (name, value) in &attrs {
                    assert_eq!(
                        table.get(name).map(String::as_str),
                        Some(value.type_name()),
                        "{name} in formats/exr.md with its type"
                    );
                    written.insert(name.clone());
                }
                assert_eq!(names.contains("fvrFrame"), frame.is_some());
                assert_eq!(names.contains("fvrLmax"), mode.series().is_some());
            }
        }
    }
    // Provenance: each name in the table with its type.
    let provenance = fvr::Provenance {
        input: Some("head.nrrd".into()),
        store: Some("/cache/x.fvrs".into()),
        content_hash: Some("ab".repeat(32)),
        combined_bands: Some((9, 45)),
        value_ops: vec!["window -1000,3000".into(), "rescale 0.001,1".into()],
    };
    for (name, value) in provenance.to_exr() {
        assert_eq!(
            table.get(&name).map(String::as_str),
            Some(value.type_name()),
            "{name}"
        );
        written.insert(name);
    }
    // A layered file: the shared names of the table, `fvrMode` listing the layers, and each
    // layer's mode attributes under its prefixed name, never unprefixed.
    let layers: Vec<FrameAttributes> = [&modes[0], &modes[2], &modes[3]]
        .into_iter()
        .map(|mode| FrameAttributes {
            basis,
            pixel: 0.5,
            mode: mode.clone(),
            gradient: GradientOperator::Sobel,
            method: methods[0].clone(),
            frame: Some((1, 4)),
            extent: [10.0, 20.0, 30.0],
        })
        .collect();
    let layered = FrameAttributes::layered_exr(&layers).unwrap();
    let mut per_mode = BTreeSet::new();
    for l in &layers {
        let single = l.to_exr();
        for (name, value) in &single {
            if name == "fvrMode" {
                continue;
            }
            let shared = layered.iter().any(|(n, v)| n == name && v == value);
            let prefixed = fvr::layered_name(l.mode.name(), name);
            let moved = layered.iter().any(|(n, v)| *n == prefixed && v == value);
            assert!(
                shared != moved,
                "{name} of {}: shared or prefixed",
                l.mode.name()
            );
            if moved {
                per_mode.insert(name.clone());
            }
        }
    }
    assert!(per_mode.contains("fvrK") && per_mode.contains("fvrLight"));
    assert!(
        !layered.iter().any(|(n, _)| per_mode.contains(n)),
        "{layered:?}"
    );
    let mode = layered.iter().find(|(n, _)| n == "fvrMode").unwrap();
    assert_eq!(
        mode.1,
        fvr_exr::AttrValue::Text("xray,contour,shaded".into())
    );
    let names: BTreeSet<_> = layered.iter().map(|(n, _)| n.clone()).collect();
    assert_eq!(names.len(), layered.len(), "no attribute twice");
    // Layers that do not share a view, or repeat a mode, are not one file.
    let mut other = layers.clone();
    other[1].pixel = 0.25;
    assert!(FrameAttributes::layered_exr(&other).is_none());
    let twice = vec![layers[0].clone(), layers[0].clone()];
    assert!(FrameAttributes::layered_exr(&twice).is_none());
    let listed: BTreeSet<_> = table.keys().cloned().collect();
    assert_eq!(
        written, listed,
        "every attribute of the spec is written by some image"
    );
}

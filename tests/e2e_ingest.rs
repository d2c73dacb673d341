//! `fvr ingest` and `fvr info` end to end: the same phantom through every format gives the
//! same store, the real scans of ../shared/data ingest with their README facts, the options
//! do what they say, every stage takes .fvol and DICOM folders, and hostile input fails
//! cleanly (non-zero exit, the file named, no panic, bounded memory).

mod common;
use common::*;
use fvr_volume::fvol;
use std::path::{Path, PathBuf};

fn info_json(path: &Path) -> serde_json::Value {
    let o = run_ok(&["info", s(path), "--json"]);
    serde_json::from_slice(&o.stdout).expect("fvr info --json prints JSON")
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn the_same_phantom_in_every_format_gives_identical_stores() {
    let dir = scratch("e2e-ingest-formats");
    let nrrd = dir.join("p.nrrd");
    phantom(
        &nrrd,
        "shepp-logan",
        &["--size", "24x20x16", "--spacing", "1, 1.5, 2"],
    );
    let vol = fvr_volume::open_lps(&nrrd).unwrap();
    let nii = dir.join("p.nii");
    let niigz = dir.join("p.nii.gz");
    let mha = dir.join("p.mha");
    let mhd = dir.join("p.mhd");
    let raw = dir.join("p.f32");
    fvr_volume::nifti::write(&nii, &vol).unwrap();
    fvr_volume::nifti::write(&niigz, &vol).unwrap();
    fvr_volume::metaimage::write(&mha, &vol).unwrap();
    fvr_volume::metaimage::write(&mhd, &vol).unwrap();
    fvr_volume::write_raw(&raw, &vol).unwrap();
    let mut stores = Vec::new();
    for (name, input, extra) in [
        ("nrrd", &nrrd, vec![]),
        ("nii", &nii, vec![]),
        ("niigz", &niigz, vec![]),
        ("mha", &mha, vec![]),
        ("mhd", &mhd, vec![]),
        (
            "raw",
            &raw,
            vec![
                "--raw-dims",
                "24,20,16",
                "--raw-type",
                "f32",
                "--raw-endian",
                "little",
                "--raw-spacing",
                "1,1.5,2",
            ],
        ),
    ] {
        let out = dir.join(format!("{name}.fvol"));
        let mut args = vec!["ingest", s(input), "-o", s(&out)];
        args.extend(extra);
        let o = run_ok(&args);
        let err = stderr(&o);
        assert!(
            !err.contains('\r') && !err.contains('\x1b'),
            "progress drawn: {err}"
        );
        stores.push((name, fvol::read(&out).unwrap()));
    }
    let (_, (h0, v0)) = &stores[0];
    assert_eq!(v0, &vol);
    assert_eq!(h0.content_hash, fvr_core::content_hash(&vol));
    for (name, (h, v)) in &stores[1..] {
        assert_eq!(v.data(), v0.data(), "{name}: samples differ");
        assert_eq!(
            h.content_hash, h0.content_hash,
            "{name}: content hash differs"
        );
        assert_eq!((h.dims, h.spacing), (h0.dims, h0.spacing), "{name}");
        assert_eq!(h.values("reader").count(), 1);
    }
    // The reader is recorded.
    assert_eq!(stores[5].1 .0.values("reader").next(), Some("raw"));
    assert_eq!(stores[3].1 .0.values("reader").next(), Some("metaimage"));
}

#[test]
fn options_window_crop_downsample_resize() {
    let dir = scratch("e2e-ingest-ops");
    let nrrd = dir.join("p.nrrd");
    phantom(&nrrd, "sphere", &["--size", "32"]);
    let vol = fvr_volume::open_lps(&nrrd).unwrap();
    let (lo, hi) = vol.value_range();
    let out = dir.join("o.fvol");
    // --window clamps.
    let w = format!("{},{}", lo + 0.1, hi - 0.1);
    run_ok(&["ingest", s(&nrrd), "-o", s(&out), "--window", &w, "-q"]);
    let (h, v) = fvol::read(&out).unwrap();
    assert_eq!(v.value_range(), (lo + 0.1, hi - 0.1));
    assert_eq!(h.original_range, [lo as f64, hi as f64]);
    assert!(h.values("operation").any(|o| o.starts_with("window")));
    // --crop auto: the sphere's bounding box.
    run_ok(&["ingest", s(&nrrd), "-o", s(&out), "--crop", "auto"]);
    let (_, c) = fvol::read(&out).unwrap();
    let box_ =
        fvr_volume::ops::auto_crop_box(&vol, fvr_volume::ops::default_background(&vol)).unwrap();
    assert_eq!(c, fvr_volume::ops::crop(&vol, &box_).unwrap());
    assert!(c.dims()[0] < 32);
    // Explicit crop.
    run_ok(&["ingest", s(&nrrd), "-o", s(&out), "--crop", "2:10,0:32,5:6"]);
    assert_eq!(fvol::read(&out).unwrap().1.dims(), [8, 32, 1]);
    // --downsample 4 and --resize 8 give 8³ voxels of 4 mm.
    run_ok(&["ingest", s(&nrrd), "-o", s(&out), "--downsample", "4"]);
    let (h, d) = fvol::read(&out).unwrap();
    assert_eq!((h.dims, h.spacing), ([8; 3], [4.0; 3]));
    assert!((d.integral() - vol.integral()).abs() < 1e-3 * vol.integral().abs());
    run_ok(&["ingest", s(&nrrd), "-o", s(&out), "--resize", "8"]);
    let h = fvol::read_header(&out).unwrap();
    assert_eq!((h.dims, h.spacing), ([8; 3], [4.0; 3]));
    // --quiet: nothing on stderr.
    let o = run_ok(&["ingest", s(&nrrd), "-o", s(&out), "--quiet"]);
    assert!(o.stderr.is_empty(), "{}", stderr(&o));
    // Bad option values fail before any work.
    for (args, needle) in [
        (
            vec!["--downsample", "2", "--resize", "8"],
            "cannot be used with",
        ),
        (vec!["--downsample", "0"], "downsample"),
        (vec!["--window", "5,1"], "window"),
        (vec!["--crop", "1:2,3"], "crop"),
        (vec!["--crop", "0:40,0:1,0:1"], "crop"),
        (vec!["--raw-dims", "2,2"], "raw"),
    ] {
        let bad = dir.join("bad.fvol");
        let mut a = vec!["ingest", s(&nrrd), "-o", s(&bad)];
        a.extend(args.iter().copied());
        let o = run(&a);
        let e = stderr(&o);
        assert!(!o.status.success(), "{a:?} succeeded");
        assert!(e.to_lowercase().contains(needle), "{a:?}: {e}");
        assert!(!bad.exists());
    }
}

#[test]
fn real_scans_ingest_with_their_readme_facts() {
    let Some(data) = shared_data() else {
        return;
    };
    let dir = scratch("e2e-ingest-real");
    // (input, dims in LPS, spacing, value range of the source as read)
    type Case<'a> = (&'a str, [usize; 3], [f64; 3], [f64; 2]);
    let cases: [Case; 5] = [
        (
            "ctchest/CTChest4.nrrd",
            [128, 128, 34],
            [3.047, 3.047, 10.0],
            [-3024.0, 3070.0],
        ),
        (
            "nifti-small/anatomical.nii",
            [33, 41, 25],
            [2.0; 3],
            [-610.0, 30393.0],
        ),
        (
            "metaimage/BrainProtonDensity3Slices.mha",
            [181, 217, 3],
            [1.0; 3],
            [0.0, 250.0],
        ),
        (
            "ct-tiny-series",
            [16, 16, 4],
            [0.488281, 0.488281, 1.25],
            [-981.0, 1489.0],
        ),
        // Axial oblique: resampled onto a 0.859 mm LPS grid (source 256x256x20).
        (
            "mr-brain-series",
            [256, 275, 189],
            [0.859375; 3],
            [0.0, 1059.0],
        ),
    ];
    for (rel, dims, spacing, range) in cases {
        let input = data.join(rel);
        let out = dir.join("v.fvol");
        let o = run_ok(&["ingest", s(&input), "-o", s(&out)]);
        let h = fvol::read_header(&out).unwrap();
        assert_eq!(h.dims, dims, "{rel}");
        for (got, want) in h.spacing.iter().zip(spacing) {
            assert!((got - want).abs() < 1e-3, "{rel}: {:?}", h.spacing);
        }
        assert_eq!(h.original_range, range, "{rel}");
        let j = info_json(&out);
        assert_eq!(j["content_hash"].as_str().unwrap(), h.hash_hex());
        let j = info_json(&input);
        assert_eq!(f64s(&j["value_range"]), range.to_vec(), "{rel}");
        if rel.contains("series") {
            assert_eq!(j["reader"], "dicom");
            // DICOM warnings are printed by fvr ingest and kept in the store.
            let e = stderr(&o);
            assert!(e.contains("warning"), "{rel}: {e}");
            assert!(h.values("warning").count() >= 1);
        }
        if rel == "mr-brain-series" {
            assert_eq!(j["dims"], serde_json::json!([256, 256, 20]));
            assert_eq!(j["lps"]["oblique"], true);
            assert!(stderr(&o).contains("resampled oblique"));
        }
    }
}

#[test]
fn every_stage_takes_stores_and_dicom_folders() {
    let Some(data) = shared_data() else {
        return;
    };
    let dir = scratch("e2e-ingest-stages");
    let store = dir.join("ct.fvol");
    let series = data.join("ct-tiny-series");
    run_ok(&["ingest", s(&series), "-o", s(&store)]);
    for input in [&store, &series] {
        let exr = dir.join("x.exr");
        run_ok(&[
            "render",
            s(input),
            "-o",
            s(&exr),
            "--dir",
            "0,1,0",
            "--up",
            "0,0,1",
        ]);
        assert!(exr.exists());
        let j = info_json(&exr);
        assert_eq!(j["kind"], "EXR image");
        std::fs::remove_file(&exr).unwrap();
        // Re-ingesting a store gives the same content.
        let again = dir.join("again.fvol");
        run_ok(&["ingest", s(input), "-o", s(&again)]);
        assert_eq!(
            fvol::read_header(&again).unwrap().content_hash,
            fvol::read_header(&store).unwrap().content_hash
        );
    }
    // A list of DICOM files works like their folder.
    let mut files: Vec<PathBuf> = std::fs::read_dir(&series)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let listed = dir.join("listed.fvol");
    let mut a = vec!["ingest"];
    a.extend(files.iter().map(|p| s(p)));
    a.extend(["-o", s(&listed)]);
    run_ok(&a);
    assert_eq!(
        fvol::read_header(&listed).unwrap().content_hash,
        fvol::read_header(&store).unwrap().content_hash
    );
}

/// Runs `fvr ARGS` under a 1 GiB address-space limit; asserts a clean failure naming `needle`.
#[track_caller]
fn assert_clean_failure(args: &[&str], needle: &str) {
    let mut cmd = std::process::Command::new("sh");
    cmd.arg("-c")
        .arg("ulimit -v 1048576; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_fvr"))
        .args(args);
    let o = cmd.output().unwrap();
    let e = stderr(&o);
    assert!(!o.status.success(), "fvr {args:?} succeeded");
    // 1 for errors, 2 for clap's usage errors; None would be a signal (abort, OOM kill).
    assert!(
        matches!(o.status.code(), Some(1) | Some(2)),
        "fvr {args:?} crashed ({:?}): {e}",
        o.status
    );
    assert!(!e.contains("panicked"), "fvr {args:?} panicked: {e}");
    assert!(
        e.to_lowercase().contains(&needle.to_lowercase()),
        "fvr {args:?}: expected {needle:?} in {e}"
    );
}

#[test]
fn hostile_inputs_fail_cleanly_in_ingest_and_info() {
    let dir = scratch("e2e-ingest-hostile");
    let out = dir.join("out.fvol");
    let nrrd = |name: &str, header: &str, payload: &[u8]| -> PathBuf {
        let p = dir.join(name);
        let mut b = header.as_bytes().to_vec();
        b.extend_from_slice(payload);
        std::fs::write(&p, b).unwrap();
        p
    };
    // A gzip stream (of a small NIfTI file: what it holds does not matter here).
    let gz = {
        let v = fvr_volume::Volume::from_fn([16, 16, 16], [1.0; 3], |i, j, k| (i ^ j ^ k) as f32)
            .unwrap();
        let p = dir.join("src.nii.gz");
        fvr_volume::nifti::write(&p, &v).unwrap();
        std::fs::read(&p).unwrap()
    };
    let cut_nii = dir.join("cut.nii.gz");
    std::fs::write(&cut_nii, &gz[..gz.len() / 2]).unwrap();
    let cases: Vec<(PathBuf, &str)> = vec![
        (
            nrrd(
                "huge.nrrd",
                "NRRD0004\ntype: float\ndimension: 3\nsizes: 10000 10000 10000\nencoding: raw\nendian: little\n\n",
                &[0u8; 64],
            ),
            "huge.nrrd",
        ),
        (
            nrrd(
                "huge-gz.nrrd",
                "NRRD0004\ntype: float\ndimension: 3\nsizes: 10000 10000 10000\nencoding: gzip\nendian: little\n\n",
                &gz,
            ),
            "huge-gz.nrrd",
        ),
        (
            nrrd(
                "zero.nrrd",
                "NRRD0004\ntype: float\ndimension: 3\nsizes: 4 0 4\nencoding: raw\nendian: little\n\n",
                &[0u8; 64],
            ),
            "zero.nrrd",
        ),
        (
            nrrd(
                "negative.nrrd",
                "NRRD0004\ntype: float\ndimension: 3\nsizes: 4 -4 4\nencoding: raw\nendian: little\n\n",
                &[0u8; 64],
            ),
            "negative.nrrd",
        ),
        (
            nrrd(
                "unknown.nrrd",
                "NRRD0004\ntype: quaternion\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nendian: little\n\n",
                &[0u8; 64],
            ),
            "quaternion",
        ),
        (
            nrrd(
                "bzip.nrrd",
                "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nencoding: bzip2\nendian: little\n\n",
                &[0u8; 64],
            ),
            "bzip2",
        ),
        (
            nrrd(
                "cut.nrrd",
                "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 16 16 16\nencoding: gzip\n\n",
                &gz[..gz.len() / 2],
            ),
            "cut.nrrd",
        ),
        (cut_nii.clone(), "cut.nii.gz"),
        (
            {
                let p = dir.join("bad.fvol");
                std::fs::write(&p, b"\x89FVOL\r\n\x1a\x09\0\0\0").unwrap();
                p
            },
            "bad.fvol",
        ),
    ];
    for (input, needle) in &cases {
        assert_clean_failure(&["ingest", s(input), "-o", s(&out)], needle);
        assert_clean_failure(&["info", s(input)], needle);
        assert!(!out.exists());
    }
    // Raw flags claiming 10^12 voxels of a small file.
    let small = dir.join("small.raw");
    std::fs::write(&small, [0u8; 100]).unwrap();
    assert_clean_failure(
        &[
            "ingest",
            s(&small),
            "-o",
            s(&out),
            "--raw-dims",
            "10000,10000,10000",
            "--raw-type",
            "u8",
        ],
        "small.raw",
    );
    assert_clean_failure(
        &[
            "ingest",
            s(&small),
            "-o",
            s(&out),
            "--raw-dims",
            "4,4,4",
            "--raw-type",
            "c64",
        ],
        "c64",
    );
    // A folder with no DICOM file.
    let empty = dir.join("no-dicom");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("notes.txt"), "hello").unwrap();
    assert_clean_failure(&["ingest", s(&empty), "-o", s(&out)], "no DICOM image file");
    assert_clean_failure(&["info", s(&empty)], "no-dicom");
    // Two series mixed in one folder: refused with the list and how to choose; --series works.
    let Some(data) = shared_data() else {
        return;
    };
    let mixed = dir.join("mixed");
    std::fs::create_dir_all(&mixed).unwrap();
    for (src, names) in [
        ("ct-tiny-series", vec!["17106", "17136", "17166"]),
        ("mr-brain-series", vec!["brain_002.dcm", "brain_003.dcm"]),
    ] {
        for n in names {
            std::fs::copy(data.join(src).join(n), mixed.join(n)).unwrap();
        }
    }
    for cmd in ["ingest", "info"] {
        let mut a = vec![cmd, s(&mixed)];
        if cmd == "ingest" {
            a.extend(["-o", s(&out)]);
        }
        assert_clean_failure(&a, "--series");
        assert_clean_failure(&a, "1.3.6.1.4.1.5962.1.1.0.0.0.1196530851.28319.0.2");
        assert_clean_failure(&a, "0.0.0.0.3.8811.2.20010413115754.12432");
    }
    assert!(!out.exists());
    run_ok(&[
        "ingest",
        s(&mixed),
        "-o",
        s(&out),
        "--series",
        "0.0.0.0.3.8811.2.20010413115754.12432",
    ]);
    assert_eq!(fvol::read_header(&out).unwrap().values("source").count(), 2);
    let stray: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(stray.is_empty(), "temporary files left: {stray:?}");
}

//! CT conventions end to end (ISSUE 16 item 4): a volume in Hounsfield units is rendered as
//! attenuation relative to water by default, exactly as with the explicit window and rescale,
//! and says so; `--hu off` keeps the values; stores refuse value flags they cannot honour;
//! `render`, `prepare` and `bench` print the warnings `info` gives; named views put the
//! patient where radiographers expect.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Output;

/// `fvr` with its own store cache `cache` (so "prepared" and "reusing" can be asserted).
fn run_in(cache: &Path, args: &[&str]) -> Output {
    fvr()
        .env("FVR_CACHE", cache)
        .args(args)
        .output()
        .expect("the fvr binary runs")
}

fn ok_in(cache: &Path, args: &[&str]) -> String {
    let o = run_in(cache, args);
    let e = stderr(&o);
    assert!(o.status.success(), "fvr {args:?} failed:\n{e}");
    e
}

fn image(path: &Path) -> Vec<f32> {
    fvr_exr::read_exr(path).unwrap().0.data
}

/// A small CT in HU without padding: air −1024..−1000 around a water body (40 HU) holding a
/// bone (1200 HU); 24×20×16 voxels of 2 mm.
fn hu_nrrd(path: &Path) {
    let vol = fvr_core::Volume::from_fn([24, 20, 16], [2.0; 3], |i, j, k| {
        let (x, y, z) = (i as f32 - 11.5, j as f32 - 9.5, k as f32 - 7.5);
        if (x / 4.0).powi(2) + (y / 3.0).powi(2) + (z / 3.0).powi(2) < 1.0 {
            1200.0
        } else if (x / 10.0).powi(2) + (y / 8.0).powi(2) + (z / 6.0).powi(2) < 1.0 {
            40.0
        } else if (i + j + k) % 7 == 0 {
            -1024.0
        } else {
            -1000.0 + (i % 5) as f32
        }
    })
    .unwrap();
    fvr_volume::nrrd::write(path, &vol).unwrap();
}

#[test]
fn hu_render_as_attenuation_by_default_exactly_as_the_explicit_window_and_rescale() {
    let dir = scratch("e2e-ct-default");
    let cache = dir.join("cache");
    let nrrd = dir.join("ct.nrrd");
    hu_nrrd(&nrrd);
    let out = |name: &str| dir.join(name);
    let view = ["--view", "ap"];
    let e = ok_in(
        &cache,
        &[&["render", s(&nrrd), "-o", s(&out("auto.exr"))], &view[..]].concat(),
    );
    assert!(
        e.contains("CT in Hounsfield units") && e.contains("--hu off"),
        "the log says what was done and how to turn it off:\n{e}"
    );
    assert!(e.contains("prepared"), "{e}");
    let e = ok_in(
        &cache,
        &[
            &[
                "render",
                s(&nrrd),
                "-o",
                s(&out("explicit.exr")),
                "--window",
                "-1000,1e9",
                "--rescale",
                "0.001,1",
            ],
            &view[..],
        ]
        .concat(),
    );
    assert!(e.contains("no automatic conversion"), "{e}");
    // The same values: the same cache key, the same image.
    assert!(e.contains("reusing the cached store"), "{e}");
    let auto = image(&out("auto.exr"));
    assert_eq!(auto, image(&out("explicit.exr")));
    // Air is 0: no pixel is negative beyond the ripple at the bone's sharp edges (a few %);
    // water and bone are positive.
    let peak = auto.iter().cloned().fold(f32::MIN, f32::max);
    let low = auto.iter().cloned().fold(f32::MAX, f32::min);
    assert!(peak > 10.0 && low > -0.05 * peak, "{low} .. {peak}");
    // --hu off: the values as stored, another store, another image (air −1000: negative).
    let e = ok_in(
        &cache,
        &[
            &["render", s(&nrrd), "-o", s(&out("off.exr")), "--hu", "off"],
            &view[..],
        ]
        .concat(),
    );
    assert!(e.contains("kept as stored (--hu off)"), "{e}");
    assert!(
        !e.contains("reusing"),
        "a converted volume's store must not serve the unconverted one:\n{e}"
    );
    let off = image(&out("off.exr"));
    assert!(off.iter().cloned().fold(f32::MAX, f32::min) < -1000.0);
    assert!(rel_l2(&off, &auto) > 0.5);
    // -q silences the log line, not the conversion.
    let e = ok_in(
        &cache,
        &[
            &["render", s(&nrrd), "-o", s(&out("q.exr")), "-q"],
            &view[..],
        ]
        .concat(),
    );
    assert!(!e.contains("Hounsfield"), "{e}");
    assert_eq!(image(&out("q.exr")), auto);
    // `fvr reference` reads the values the same way (march vs Fourier within the kernel's error).
    ok_in(
        &cache,
        &[
            &["reference", s(&nrrd), "-o", s(&out("ref.exr"))],
            &view[..],
        ]
        .concat(),
    );
    let r = image(&out("ref.exr"));
    assert!(rel_l2(&auto, &r) < 0.05, "{}", rel_l2(&auto, &r));
}

#[test]
fn ingest_converts_too_records_it_and_a_converted_fvol_is_not_converted_again() {
    let dir = scratch("e2e-ct-ingest");
    let cache = dir.join("cache");
    let nrrd = dir.join("ct.nrrd");
    hu_nrrd(&nrrd);
    let fvol = dir.join("ct.fvol");
    let e = ok_in(&cache, &["ingest", s(&nrrd), "-o", s(&fvol)]);
    assert!(e.contains("CT in Hounsfield units"), "{e}");
    let h = fvr_volume::fvol::read_header(&fvol).unwrap();
    assert!(
        h.values("operation").any(|o| o == fvr::HU_PROVENANCE),
        "{:?}",
        h.metadata
    );
    assert!(h.sample_range[0] >= 0.0, "{:?}", h.sample_range);
    // Rendering the .fvol: no second conversion, no warning, the image of the NRRD.
    let a = dir.join("a.exr");
    let b = dir.join("b.exr");
    let e = ok_in(&cache, &["render", s(&fvol), "-o", s(&a)]);
    assert!(!e.contains("Hounsfield"), "{e}");
    ok_in(&cache, &["render", s(&nrrd), "-o", s(&b)]);
    assert_eq!(image(&a), image(&b));
    // Re-ingesting the store keeps its content (not converted twice).
    let again = dir.join("again.fvol");
    ok_in(&cache, &["ingest", s(&fvol), "-o", s(&again)]);
    assert_eq!(
        fvr_volume::fvol::read_header(&again).unwrap().content_hash,
        h.content_hash
    );
    // A .fvol kept in HU is streamed as stored, with a warning saying how to convert it.
    let raw = dir.join("raw.fvol");
    ok_in(&cache, &["ingest", s(&nrrd), "-o", s(&raw), "--hu", "off"]);
    let e = ok_in(&cache, &["render", s(&raw), "-o", s(&a)]);
    assert!(
        e.contains("warning") && e.contains("not converted") && e.contains("fvr ingest"),
        "{e}"
    );
    let e = ok_in(&cache, &["render", s(&raw), "-o", s(&a), "--hu", "off"]);
    assert!(!e.contains("Hounsfield"), "{e}");
}

#[test]
fn stores_refuse_value_flags_they_cannot_honour() {
    let dir = scratch("e2e-ct-refuse");
    let cache = dir.join("cache");
    let nrrd = dir.join("ct.nrrd");
    hu_nrrd(&nrrd);
    let fvol = dir.join("ct.fvol");
    ok_in(&cache, &["ingest", s(&nrrd), "-o", s(&fvol), "-q"]);
    let fvrs = dir.join("ct.fvrs");
    ok_in(&cache, &["prepare", s(&nrrd), "-o", s(&fvrs), "-q"]);
    let exr = dir.join("x.exr");
    for (input, flags, says) in [
        (&fvrs, vec!["--window", "-1000,3000"], "spectrum store"),
        (&fvrs, vec!["--hu", "on"], "spectrum store"),
        (&fvol, vec!["--rescale", "0.001,1"], "streamed"),
        (&fvol, vec!["--hu", "on"], "streamed"),
        (&nrrd, vec!["--hu", "on", "--window", "0,1"], "either"),
    ] {
        let mut args = vec!["render", s(input), "-o", s(&exr)];
        args.extend(&flags);
        let o = run_in(&cache, &args);
        let e = stderr(&o);
        assert!(!o.status.success(), "{args:?} must fail");
        assert!(!e.contains("panicked"), "{e}");
        assert!(e.contains(says), "{args:?}: {e}");
        if input != &nrrd {
            assert!(e.contains(s(input)), "the file is named: {e}");
        }
    }
    // A default render of the store is fine: nothing is asked of the values.
    ok_in(&cache, &["render", s(&fvrs), "-o", s(&exr)]);
    // --view and --dir contradict each other.
    let o = run_in(
        &cache,
        &[
            "render",
            s(&nrrd),
            "-o",
            s(&exr),
            "--view",
            "ap",
            "--dir",
            "1,0,0",
        ],
    );
    assert!(!o.status.success());
    let o = run_in(
        &cache,
        &["render", s(&nrrd), "-o", s(&exr), "--view", "side"],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("lat-left"), "{}", stderr(&o));
}

/// Where a bright blob at the patient's left, anterior and superior (+x, −y, +z in LPS) lands
/// in each named view's image: the signs of its (right, up) image coordinates.
#[test]
fn named_views_put_the_patient_where_radiographers_expect() {
    let dir = scratch("e2e-ct-views");
    let cache = dir.join("cache");
    let nrrd = dir.join("blob.nrrd");
    let n = 24;
    let c = (n as f32 - 1.0) / 2.0;
    let vol = fvr_core::Volume::from_fn([n; 3], [1.0; 3], |i, j, k| {
        let (x, y, z) = (i as f32 - c, j as f32 - c, k as f32 - c);
        // Centre (+6 L, −4 A… i.e. y = −4, +5 S), radius 2.5.
        if (x - 6.0).powi(2) + (y + 4.0).powi(2) + (z - 5.0).powi(2) < 6.25 {
            1.0
        } else {
            0.0
        }
    })
    .unwrap();
    fvr_volume::nrrd::write(&nrrd, &vol).unwrap();
    // (view, image right coordinate, image up coordinate) of the blob's centre.
    for (view, right, up) in [
        ("ap", 6.0, 5.0),              // the patient's left on the image's right, head up
        ("pa", -6.0, 5.0),             // seen from behind
        ("lat-left", 4.0, 5.0),        // rays right → left: anterior on the right
        ("lat-right", -4.0, 5.0),      // anterior on the left
        ("axial", 6.0, 4.0),           // from the feet: left on the right, anterior up
        ("axial-superior", -6.0, 4.0), // from the head: left on the left, anterior up
    ] {
        let exr = dir.join(format!("{view}.exr"));
        ok_in(
            &cache,
            &["render", s(&nrrd), "-o", s(&exr), "--view", view, "-q"],
        );
        let (img, _) = fvr_exr::read_exr(&exr).unwrap();
        let (w, h) = (img.width, img.height);
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for row in 0..h {
            for col in 0..w {
                let v = img.data[row * w + col].max(0.0) as f64;
                sx += v * (col as f64 - (w as f64 - 1.0) / 2.0);
                sy += v * ((h as f64 - 1.0) / 2.0 - row as f64);
                sw += v;
            }
        }
        let (x, y) = (sx / sw, sy / sw);
        assert!(
            (x - right).abs() < 0.5 && (y - up).abs() < 0.5,
            "{view}: blob at ({x:.2}, {y:.2}), want ({right}, {up})"
        );
    }
}

fn tiny_series() -> Option<PathBuf> {
    let data = shared_data()?;
    let p = data.join("ct-tiny-series");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipped: {} is absent", p.display());
        None
    }
}

#[test]
fn render_prepare_and_bench_print_the_warnings_info_gives() {
    let Some(series) = tiny_series() else {
        return;
    };
    let dir = scratch("e2e-ct-warnings");
    let cache = dir.join("cache");
    let o = run_ok(&["info", s(&series), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let warnings: Vec<String> = j["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap().to_string())
        .collect();
    assert!(
        warnings.iter().any(|w| w.contains("202.500 mm")),
        "{warnings:?}"
    );
    let fvol = dir.join("tiny.fvol");
    let exr = dir.join("t.exr");
    ok_in(&cache, &["ingest", s(&series), "-o", s(&fvol), "-q"]);
    for (input, args) in [
        (&series, vec!["render", "-o", s(&exr), "-q"]),
        (&fvol, vec!["render", "-o", s(&exr), "-q"]),
        (&series, vec!["prepare", "-q"]),
        (&fvol, vec!["prepare", "-q"]),
        (&series, vec!["bench", "--views", "1"]),
        (&fvol, vec!["bench", "--views", "1"]),
        (&series, vec!["reference", "-o", s(&exr), "-q"]),
    ] {
        let mut all = vec![args[0], s(input)];
        all.extend(&args[1..]);
        let e = ok_in(&cache, &all);
        for w in &warnings {
            assert!(e.contains(w.as_str()), "{all:?} does not warn {w:?}:\n{e}");
        }
    }
    // The series is DICOM Modality CT: converted, and said so.
    let e = ok_in(&cache, &["render", s(&series), "-o", s(&exr)]);
    assert!(e.contains("DICOM Modality CT"), "{e}");
}

#[test]
fn the_ct_chest_renders_as_attenuation_by_default() {
    let Some(data) = shared_data() else {
        return;
    };
    let chest = data.join("ctchest/CTChest4.nrrd");
    if !chest.exists() {
        eprintln!("skipped: {} is absent", chest.display());
        return;
    }
    let dir = scratch("e2e-ct-chest");
    let cache = dir.join("cache");
    let (a, b) = (dir.join("a.exr"), dir.join("b.exr"));
    let e = ok_in(&cache, &["render", s(&chest), "-o", s(&a), "--view", "ap"]);
    // Padded with −3024 outside the field of view, downsampled: still plainly CT.
    assert!(
        e.contains("CT in Hounsfield units") && e.contains("padding value -3024"),
        "{e}"
    );
    ok_in(
        &cache,
        &[
            "render",
            s(&chest),
            "-o",
            s(&b),
            "--view",
            "ap",
            "--window",
            "-1000,100000",
            "--rescale",
            "0.001,1",
        ],
    );
    let img = image(&a);
    assert_eq!(img, image(&b));
    let peak = img.iter().cloned().fold(f32::MIN, f32::max);
    let low = img.iter().cloned().fold(f32::MAX, f32::min);
    assert!(
        low > -0.01 * peak,
        "air is 0, not negative: {low} .. {peak}"
    );
}

//! End to end: `fvr render` finds, reuses or builds spectrum stores, and renders a store given
//! directly; stores serve smaller requests; damaged stores are errors.

mod common;
use common::*;

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn second_render_reuses_the_cached_store() {
    let dir = scratch("e2e-store-reuse");
    let cache = dir.join("cache");
    let vol = dir.join("g.nrrd");
    gaussians_nrrd(&vol, "20x18x16", 12);
    let out = dir.join("a.exr");
    let render = |extra: &[&str]| {
        let mut args = vec!["render", s(&vol), "-o", s(&out), "--dir", "1,2,-1"];
        args.extend_from_slice(extra);
        let o = fvr().env("FVR_CACHE", &cache).args(&args).output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        (stderr(&o), fvr_exr::read_exr(&out).unwrap().0)
    };
    let (first, img1) = render(&[]);
    assert!(first.contains("prepared"), "{first}");
    let (second, img2) = render(&[]);
    assert!(second.contains("reusing the cached store"), "{second}");
    assert_eq!(img1.data, img2.data);
    // The in-memory path gives the same image.
    let (_, img3) = render(&["--no-cache"]);
    let want: Vec<f64> = img1.data.iter().map(|&v| v as f64).collect();
    assert!(rel_l2(&img3.data, &want) < 1e-6);
    // A contour store with L = 6 serves a request for L = 4.
    let (c6, _) = render(&["--mode", "contour", "--lmax", "6"]);
    assert!(c6.contains("prepared"), "{c6}");
    let (c4, _) = render(&["--mode", "contour", "--lmax", "4"]);
    assert!(c4.contains("reusing the cached store"), "{c4}");
    // fvr cache list names the stores.
    let o = fvr()
        .env("FVR_CACHE", &cache)
        .args(["cache", "list"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_store_renders_directly_and_damage_is_an_error() {
    let dir = scratch("e2e-store-direct");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "18", "--seed", "3"]);
    let store = dir.join("g.fvrs");
    run_ok(&["prepare", s(&vol), "--modes", "xray", "-o", s(&store)]);
    let out = dir.join("s.exr");
    let o = run_ok(&["render", s(&store), "-o", s(&out), "--dir", "0,0,-1"]);
    assert!(stderr(&o).contains("rendering the store"), "{}", stderr(&o));
    let direct = fvr_exr::read_exr(&out).unwrap().0;
    let plain = dir.join("p.exr");
    run_ok(&[
        "render",
        s(&vol),
        "-o",
        s(&plain),
        "--dir",
        "0,0,-1",
        "--no-cache",
        "-q",
    ]);
    let want: Vec<f64> = fvr_exr::read_exr(&plain)
        .unwrap()
        .0
        .data
        .iter()
        .map(|&v| v as f64)
        .collect();
    assert!(rel_l2(&direct.data, &want) < 1e-6);
    // The store lacks the contour bands: a clear error, no output.
    let c = dir.join("c.exr");
    let o = run(&["render", s(&store), "-o", s(&c), "--mode", "contour"]);
    assert!(
        !o.status.success() && stderr(&o).contains("needs"),
        "{}",
        stderr(&o)
    );
    assert!(!c.exists());
    // Truncated: an error naming the file.
    let bytes = std::fs::read(&store).unwrap();
    let cut = dir.join("cut.fvrs");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let o = run(&["render", s(&cut), "-o", s(&c)]);
    assert!(
        !o.status.success() && stderr(&o).contains("cut.fvrs") && !stderr(&o).contains("panicked"),
        "{}",
        stderr(&o)
    );
    assert!(!c.exists());
    // One corrupt brick (a byte flipped in brick 0, which holds the DC row every view reads):
    // exit code 1, the store and the brick named, no image — through the brick cache and
    // decoded whole.
    let bad = dir.join("bad.fvrs");
    run_ok(&["prepare", s(&vol), "--brick", "2x2", "-o", s(&bad), "-q"]);
    let at = fvr_store::SpectrumStore::open(&bad)
        .unwrap()
        .brick_bytes(0)
        .unwrap();
    let mut b = std::fs::read(&bad).unwrap();
    b[((at.start + at.end) / 2) as usize] ^= 0x5a;
    std::fs::write(&bad, b).unwrap();
    for memory in ["64KiB", "1GiB"] {
        let o = run(&[
            "render",
            s(&bad),
            "-o",
            s(&c),
            "--turntable",
            "3",
            "--memory",
            memory,
        ]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert!(
            e.contains("bad.fvrs") && e.contains("brick 0") && !e.contains("panicked"),
            "{e}"
        );
        assert!(!c.exists() && !common::frame_exists(&c), "{e}");
    }
}

/// A turntable from a store read through a tiny brick cache renders in one pass per batch and
/// gives the frames of the same turntable from the store loaded into memory.
#[test]
fn a_turntable_through_a_small_cache_matches_the_store_in_memory() {
    let dir = scratch("e2e-store-batch");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "20", "--seed", "4"]);
    let store = dir.join("g.fvrs");
    run_ok(&["prepare", s(&vol), "--modes", "xray", "-o", s(&store)]);
    let mapped = dir.join("m.exr");
    let o = run_ok(&[
        "render",
        s(&store),
        "-o",
        s(&mapped),
        "--turntable",
        "5",
        "--memory",
        "64KiB",
    ]);
    assert!(
        stderr(&o).contains("5 views in batches of up to")
            && stderr(&o).contains("one pass over the store"),
        "{}",
        stderr(&o)
    );
    // "brick cache of … MiB: N decodes of M bricks": each brick decoded at most once.
    let log = stderr(&o);
    let line = log
        .lines()
        .find(|l| l.contains("decodes of"))
        .unwrap_or_else(|| panic!("{log}"));
    let numbers: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    let (decodes, bricks) = (numbers[numbers.len() - 2], numbers[numbers.len() - 1]);
    assert!(decodes <= bricks && bricks > 4, "{line}");
    let loaded = dir.join("l.exr");
    let o = run_ok(&["render", s(&store), "-o", s(&loaded), "--turntable", "5"]);
    assert!(!stderr(&o).contains("one pass"), "{}", stderr(&o));
    for f in 0..5 {
        let name = |p: &std::path::Path| {
            p.with_file_name(format!(
                "{}.{f:04}.exr",
                p.file_stem().unwrap().to_str().unwrap()
            ))
        };
        let a = fvr_exr::read_exr(&name(&mapped)).unwrap().0;
        let b = fvr_exr::read_exr(&name(&loaded)).unwrap().0;
        let want: Vec<f64> = b.data.iter().map(|&v| v as f64).collect();
        let err = rel_l2(&a.data, &want);
        assert!(err < 1e-6, "frame {f}: {err}");
    }
}

/// A .fvol is looked up in the cache by the content hash its header records: the store made
/// from the same volume in another format serves it, without loading the samples; a miss
/// prepares from the file, and one whose samples are damaged is an error naming the file.
#[test]
fn a_fvol_render_finds_the_store_by_its_header() {
    let dir = scratch("e2e-store-fvol");
    let cache = dir.join("cache");
    let nrrd = dir.join("g.nrrd");
    let fvol = dir.join("g.fvol");
    gaussians_nrrd(&nrrd, "18x20x16", 4);
    run_ok(&["ingest", s(&nrrd), "-o", s(&fvol)]);
    let out = dir.join("a.exr");
    let render = |input: &std::path::Path, extra: &[&str]| {
        let mut args = vec!["render", s(input), "-o", s(&out), "--dir", "1,-2,1"];
        args.extend_from_slice(extra);
        let o = fvr().env("FVR_CACHE", &cache).args(&args).output().unwrap();
        (o.status.success(), stderr(&o))
    };
    let (ok, log) = render(&nrrd, &[]);
    assert!(ok && log.contains("prepared"), "{log}");
    let from_nrrd = fvr_exr::read_exr(&out).unwrap().0;
    let (ok, log) = render(&fvol, &[]);
    assert!(ok, "{log}");
    assert!(log.contains("samples not loaded"), "{log}");
    assert!(log.contains("reusing the cached store"), "{log}");
    assert_eq!(fvr_exr::read_exr(&out).unwrap().0.data, from_nrrd.data);
    // A request no store serves prepares from the .fvol itself.
    let (ok, log) = render(&fvol, &["--pad", "1.5"]);
    assert!(ok && log.contains("prepared"), "{log}");
    // Damaged samples: a miss verifies them first and fails, naming the file.
    let mut bytes = std::fs::read(&fvol).unwrap();
    let n = bytes.len();
    bytes[n - 9] ^= 0x5a;
    std::fs::write(&fvol, &bytes).unwrap();
    let (ok, log) = render(&fvol, &["--pad", "3"]);
    assert!(!ok, "{log}");
    assert!(log.contains("g.fvol") && log.contains("checksum"), "{log}");
    assert!(!log.contains("panicked"), "{log}");
}

/// `fvr info` describes a spectrum store from its manifest: what it was prepared from and how.
#[test]
fn info_describes_a_spectrum_store() {
    let dir = scratch("e2e-store-info");
    let nrrd = dir.join("g.nrrd");
    let fvol = dir.join("g.fvol");
    let store = dir.join("g.fvrs");
    gaussians_nrrd(&nrrd, "12x10x9", 1);
    run_ok(&["ingest", s(&nrrd), "-o", s(&fvol)]);
    run_ok(&[
        "prepare",
        s(&fvol),
        "--modes",
        "xray,contour",
        "--lmax",
        "2",
        "--pad",
        "1.5",
        "--interp",
        "linear",
        "--precision",
        "f16",
        "--zstd-level",
        "3",
        "--brick",
        "4x2",
        "-o",
        s(&store),
    ]);
    let info = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_slice(&run_ok(&["info", "--json", s(p)]).stdout).unwrap()
    };
    let j = info(&store);
    assert_eq!(j["kind"], "spectrum store (.fvrs)");
    assert_eq!(j["dims"], serde_json::json!([12, 10, 9]));
    assert_eq!(j["pad"], 1.5);
    assert_eq!(j["kernel"], "linear:2");
    assert_eq!(j["precision"], "f16");
    assert_eq!(j["brick_rows"], serde_json::json!([4, 2]));
    // Density and the 6 SH bands of degree ≤ 2 with a non-zero contour coefficient (l = 0, 2).
    assert_eq!(j["bands"], 7, "{j}");
    assert_eq!(j["bands_summary"], "density + 6 SH (L = 2)", "{j}");
    assert!(j["codec"].as_str().unwrap().contains("zstd"), "{j}");
    assert_eq!(j["file_bytes"], std::fs::metadata(&store).unwrap().len());
    // The same volume identity as the .fvol it was prepared from.
    assert_eq!(j["content_hash"], info(&fvol)["content_hash"]);
    // The text form carries the same facts.
    let text = String::from_utf8(run_ok(&["info", s(&store)]).stdout).unwrap();
    assert!(
        text.contains("kernel: linear:2") && text.contains("precision: f16"),
        "{text}"
    );
    // A truncated store is an error naming the file.
    let bytes = std::fs::read(&store).unwrap();
    std::fs::write(&store, &bytes[..bytes.len() - 10]).unwrap();
    let o = run(&["info", s(&store)]);
    let err = stderr(&o);
    assert!(!o.status.success() && err.contains("g.fvrs"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

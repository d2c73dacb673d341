//! End to end: `fvr render` finds, reuses or builds spectrum stores, and renders a store given
//! directly; stores serve smaller requests; damaged stores are errors.

mod common;
use common::*;
use std::path::Path;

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
    // --json: one entry per store, with its modes.
    let o = fvr()
        .env("FVR_CACHE", &cache)
        .args(["cache", "list", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let listed: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    let stores: Vec<&serde_json::Value> = listed
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "store")
        .collect();
    assert_eq!(stores.len(), 2, "{listed}");
    let modes: Vec<String> = stores.iter().map(|e| e["modes"].to_string()).collect();
    assert!(modes.iter().any(|m| m.contains("xray")), "{modes:?}");
    assert!(modes.iter().any(|m| m.contains("contour")), "{modes:?}");
    assert!(stores.iter().all(|e| e["bytes"].as_u64().unwrap() > 0));
    // Each names its source file and when it was made (store format 4).
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs();
    for e in &stores {
        let source = e["source"].as_str().expect("a source");
        assert!(
            source.ends_with(".nrrd") && Path::new(source).is_absolute(),
            "{e}"
        );
        let made = e["created_unix"].as_u64().expect("a creation time");
        assert!(made <= now && made + 600 >= now, "{e}");
    }
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let o = fvr()
        .env("FVR_CACHE", &cache)
        .args(["cache", "list"])
        .output()
        .unwrap();
    let listing = String::from_utf8_lossy(&o.stdout);
    assert!(
        listing.contains(", from /") && listing.contains("(made 20"),
        "{listing}"
    );
    let path = stores[0]["path"].as_str().unwrap();
    let info = String::from_utf8_lossy(&run_ok(&["info", path]).stdout).to_string();
    let source = stores[0]["source"].as_str().unwrap();
    assert!(
        info.contains(source) && info.contains("created: 20"),
        "{info} {text}"
    );
    // A dry run with a zero size limit names both stores and removes nothing.
    let o = fvr()
        .env("FVR_CACHE", &cache)
        .args(["cache", "gc", "--max-size", "0", "--dry-run"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        said.matches("would remove ").count(),
        3,
        "two stores and the total: {said}"
    );
    assert!(said.contains("over the size limit"), "{said}");
    let count_stores = || {
        fvr_store::list_cache(&cache)
            .unwrap()
            .iter()
            .filter(|e| !e.temporary && !e.quarantined)
            .count()
    };
    assert_eq!(count_stores(), 2);
    // Bad limits are refused.
    for (flag, value) in [
        ("--max-age", "3 weeks"),
        ("--max-age", "5y"),
        ("--max-size", "lots"),
    ] {
        let o = fvr()
            .env("FVR_CACHE", &cache)
            .args(["cache", "gc", flag, value])
            .output()
            .unwrap();
        assert!(!o.status.success(), "{flag} {value} accepted");
    }
    // The two prepares left their (idle) key lock files: gc removes them and says so.
    let locks = || {
        std::fs::read_dir(&cache)
            .unwrap()
            .filter(|e| {
                let name = e.as_ref().unwrap().file_name();
                name.to_string_lossy().starts_with(fvr_store::LOCK_PREFIX)
            })
            .count()
    };
    assert_eq!(locks(), 2);
    let o = fvr()
        .env("FVR_CACHE", &cache)
        .args(["cache", "gc"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("and 2 idle lock file(s)"), "{said}");
    assert!(
        said.contains("at most 20.0 GiB"),
        "the default limits: {said}"
    );
    assert_eq!(locks(), 0);
    assert_eq!(count_stores(), 2, "the defaults keep fresh, small stores");
}

#[test]
fn a_store_renders_directly_and_damage_is_an_error() {
    let dir = scratch("e2e-store-direct");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "18", "--seed", "3"]);
    let store = dir.join("g.fvrs");
    run_ok(&["prepare", s(&vol), "--modes", "xray", "-o", s(&store)]);
    let out = dir.join("s.exr");
    // Flags about building a store cannot apply to a store given as input: refused.
    for (flag, says) in [
        ("--no-cache", "--no-cache"),
        ("--general-store", "--general-store"),
    ] {
        let o = run(&["render", s(&store), "-o", s(&out), flag]);
        assert_eq!(o.status.code(), Some(1), "{flag}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(says) && stderr(&o).contains("g.fvrs"),
            "{}",
            stderr(&o)
        );
        assert!(!out.exists());
    }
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
    // exit code 1, the store and the brick named, no image — through a tiny brick cache and
    // a large one (a single view reads lazily whatever the memory; a store decoded whole on
    // opening meets the damage in a_corrupt_cached_store_is_quarantined_and_prepared_again).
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
    // More views than are read lazily, so that the second render loads the store whole.
    let n = fvr::LAZY_VIEWS + 1;
    let count = n.to_string();
    let mapped = dir.join("m.exr");
    let o = run_ok(&[
        "render",
        s(&store),
        "-o",
        s(&mapped),
        "--turntable",
        &count,
        "--memory",
        "64KiB",
    ]);
    assert!(
        stderr(&o).contains(&format!("{n} views in batches of up to"))
            && stderr(&o).contains("one pass over the store"),
        "{}",
        stderr(&o)
    );
    // "brick cache of … MiB: N decodes of M bricks (… MiB decoded)": each brick decoded at
    // most once.
    let log = stderr(&o);
    let line = log
        .lines()
        .find(|l| l.contains("decodes of"))
        .unwrap_or_else(|| panic!("{log}"));
    let numbers: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    let (decodes, bricks) = (numbers[1], numbers[2]);
    assert!(decodes <= bricks && bricks > 4, "{line}");
    let loaded = dir.join("l.exr");
    let o = run_ok(&["render", s(&store), "-o", s(&loaded), "--turntable", &count]);
    assert!(!stderr(&o).contains("one pass"), "{}", stderr(&o));
    for f in 0..n {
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
    // Two kinds of band, two band groups (brick sets): format version 5.
    assert_eq!(j["band_groups"], serde_json::json!([1, 6]), "{j}");
    assert_eq!(j["format_version"], 5, "{j}");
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

/// Flips one byte in the middle of brick 0 (it holds the DC row every view reads).
fn corrupt_brick0(path: &std::path::Path) {
    let at = fvr_store::SpectrumStore::open(path)
        .unwrap()
        .brick_bytes(0)
        .unwrap();
    let mut b = std::fs::read(path).unwrap();
    b[((at.start + at.end) / 2) as usize] ^= 0x5a;
    std::fs::write(path, b).unwrap();
}

/// The visible stores and the quarantined files in a cache directory.
fn cache_files(cache: &std::path::Path) -> (Vec<std::path::PathBuf>, usize) {
    let mut stores = Vec::new();
    let mut quarantined = 0;
    for e in std::fs::read_dir(cache).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.starts_with(fvr_store::QUARANTINE_PREFIX) {
            quarantined += 1;
        } else if name.ends_with(".fvrs") && !name.starts_with('.') {
            stores.push(p);
        }
    }
    (stores, quarantined)
}

/// ISSUE 14 finding 4 through the binary: a cached store with a corrupt brick no longer blocks
/// rendering. Read through the brick cache (the render meets the damage) or decoded whole
/// (opening meets it), `render` warns naming the file and the brick, quarantines the store,
/// prepares it again and writes the intact image; `prepare` without --force verifies the
/// bricks instead of reporting the damaged store as serving; `cache list` shows the
/// quarantined file and `gc` removes it. A store given as the input still fails, untouched.
#[test]
fn a_corrupt_cached_store_is_quarantined_and_prepared_again() {
    let dir = scratch("e2e-store-quarantine");
    let cache = dir.join("cache");
    let vol = dir.join("g.nrrd");
    gaussians_nrrd(&vol, "18x16x16", 9);
    let out = dir.join("a.exr");
    let cached = |args: &[&str]| {
        let o = fvr().env("FVR_CACHE", &cache).args(args).output().unwrap();
        (o.status.code(), stderr(&o))
    };
    // More views than are read lazily: with 1 GiB the store is decoded whole on opening.
    let n = fvr::LAZY_VIEWS + 1;
    let count = n.to_string();
    let render = |extra: &[&str]| {
        let mut args = vec!["render", s(&vol), "-o", s(&out), "--turntable", &count];
        args.extend_from_slice(extra);
        let (code, log) = cached(&args);
        assert_eq!(code, Some(0), "{log}");
        let frames: Vec<Vec<f32>> = (0..n)
            .map(|i| fvr_exr::read_exr(&fvr::frame_path(&out, i)).unwrap().0.data)
            .collect();
        (log, frames)
    };
    let (log, want) = render(&[]);
    assert!(log.contains("prepared"), "{log}");
    let (stores, _) = cache_files(&cache);
    assert_eq!(stores.len(), 1);
    let store = stores[0].clone();
    let name = store.file_name().unwrap().to_string_lossy().into_owned();
    for (n, memory) in ["64KiB", "1GiB"].into_iter().enumerate() {
        corrupt_brick0(&store);
        let (log, frames) = render(&["--memory", memory]);
        assert!(
            log.contains("warning")
                && log.contains(&name)
                && log.contains("brick 0")
                && log.contains("quarantined"),
            "{memory}: {log}"
        );
        assert!(!log.contains("panicked"), "{log}");
        for (got, want) in frames.iter().zip(&want) {
            let err = rel_l2(got, want);
            assert!(err < 1e-6, "{memory}: {err:e}");
        }
        fvr_store::SpectrumStore::open(&store)
            .unwrap()
            .verify()
            .unwrap();
        // One hidden file per quarantine (each process names it by its pid).
        assert_eq!(
            cache_files(&cache),
            (vec![store.clone()], n + 1),
            "{memory}"
        );
    }
    // `prepare` without --force checks every brick of the store it would report as serving.
    corrupt_brick0(&store);
    let (code, log) = cached(&["prepare", s(&vol)]);
    assert_eq!(code, Some(0), "{log}");
    assert!(
        log.contains(&name) && log.contains("brick 0") && log.contains("quarantined"),
        "{log}"
    );
    assert!(!log.contains("already holds"), "{log}");
    assert_eq!(cache_files(&cache).1, 3);
    let (code, log) = cached(&["prepare", s(&vol)]);
    assert_eq!(code, Some(0), "{log}");
    assert!(
        log.contains("already holds") && !log.contains("warning"),
        "{log}"
    );
    let (code, list) = {
        let o = fvr()
            .env("FVR_CACHE", &cache)
            .args(["cache", "list"])
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
        )
    };
    assert_eq!(code, Some(0));
    assert!(list.contains("quarantined"), "{list}");
    let (code, log) = cached(&["cache", "gc", "--max-size", "100GiB"]);
    assert_eq!(code, Some(0), "{log}");
    assert_eq!(cache_files(&cache), (vec![store.clone()], 0));
    // A store given as the input is the user's: an error naming it, and left as it is.
    let mine = dir.join("mine.fvrs");
    run_ok(&["prepare", s(&vol), "-o", s(&mine), "-q"]);
    corrupt_brick0(&mine);
    let bytes = std::fs::read(&mine).unwrap();
    let c = dir.join("c.exr");
    for memory in ["64KiB", "1GiB"] {
        let (code, log) = cached(&["render", s(&mine), "-o", s(&c), "--memory", memory]);
        assert_eq!(code, Some(1), "{log}");
        assert!(
            log.contains("mine.fvrs") && log.contains("brick 0"),
            "{log}"
        );
        assert!(!log.contains("quarantined"), "{log}");
        assert_eq!(std::fs::read(&mine).unwrap(), bytes);
        assert!(!c.exists());
    }
    let mut left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("mine"))
        .collect();
    left.sort();
    assert_eq!(left, vec!["mine.fvrs".to_string()]);
}

/// The `fvrGradient` an EXR states.
fn gradient_of(path: &std::path::Path) -> String {
    let (_, attrs) = fvr_exr::read_exr(path).unwrap();
    match attrs.iter().find(|(k, _)| k == "fvrGradient") {
        Some((_, fvr_exr::AttrValue::Text(t))) => t.clone(),
        other => panic!("fvrGradient: {other:?}"),
    }
}

/// ISSUE 14 finding 7 through the binary: a contour store of central differences asked for
/// `--gradient sobel` is refused, naming the file, what it holds and what was asked (it gave
/// central's pixels under `fvrGradient: sobel`); without the flag it renders with its own
/// operator and says so, also for a Sobel store (the flag's default is not what was used);
/// `--pad`, `--interp` and a bound f16 samples cannot keep are refused too. From a volume the
/// cache honours the request with a store of Sobel's bands.
#[test]
fn a_store_input_refuses_what_it_cannot_honour_and_states_what_it_used() {
    let dir = scratch("e2e-store-request");
    let cache = dir.join("cache");
    let vol = dir.join("g.nrrd");
    gaussians_nrrd(&vol, "16", 5);
    let prep = |name: &str, extra: &[&str]| {
        let p = dir.join(name);
        let mut args = vec!["prepare", s(&vol), "--modes", "contour", "--lmax", "2"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", s(&p), "-q"]);
        run_ok(&args);
        p
    };
    let central = prep("central.fvrs", &[]);
    let sobel = prep("sobel.fvrs", &["--gradient", "sobel"]);
    let half = prep("half.fvrs", &["--precision", "f16"]);
    let out = dir.join("c.exr");
    let render = |input: &std::path::Path, extra: &[&str]| {
        let _ = std::fs::remove_file(&out);
        let mut args = vec!["render", s(input), "-o", s(&out), "--mode", "contour"];
        args.extend_from_slice(&["--lmax", "2", "--dir", "1,2,-1"]);
        args.extend_from_slice(extra);
        let o = fvr().env("FVR_CACHE", &cache).args(&args).output().unwrap();
        (o.status.code(), stderr(&o))
    };
    let refused = |input: &std::path::Path, extra: &[&str], says: &[&str]| {
        let (code, log) = render(input, extra);
        assert_eq!(code, Some(1), "{extra:?}: {log}");
        let file = input.file_name().unwrap().to_str().unwrap();
        assert!(log.contains(file), "{extra:?}: {log}");
        for w in says {
            assert!(log.contains(w), "{extra:?}: {w:?} not in {log}");
        }
        assert!(!out.exists() && !log.contains("panicked"), "{log}");
    };
    refused(
        &central,
        &["--gradient", "sobel"],
        &["central gradient", "--gradient sobel cannot be honoured"],
    );
    refused(&central, &["--pad", "3"], &["pad 2", "--pad 3"]);
    refused(&central, &["--interp", "linear"], &["--interp linear"]);
    refused(&half, &["--quality", "exact"], &["f16", "1e-5"]);
    // Nothing asked: the store's own operator, stated.
    for (store, g) in [(&central, "central"), (&sobel, "sobel")] {
        let (code, log) = render(store, &[]);
        assert_eq!(code, Some(0), "{log}");
        assert_eq!(gradient_of(&out), g);
    }
    let (code, log) = render(&sobel, &["--gradient", "sobel"]);
    assert_eq!(code, Some(0), "{log}");
    assert_eq!(gradient_of(&out), "sobel");
    let (code, log) = render(&half, &["--quality", "balanced"]);
    assert_eq!(code, Some(0), "{log}");
    // From the volume: the cache prepares a store for each operator.
    let (code, log) = render(&vol, &[]);
    assert!(code == Some(0) && log.contains("prepared"), "{log}");
    assert_eq!(gradient_of(&out), "central");
    let (code, log) = render(&vol, &["--gradient", "sobel"]);
    assert!(code == Some(0) && log.contains("prepared"), "{log}");
    assert_eq!(gradient_of(&out), "sobel");
    let from_cache = fvr_exr::read_exr(&out).unwrap().0.data;
    let (code, log) = render(&sobel, &[]);
    assert_eq!(code, Some(0), "{log}");
    let from_store = fvr_exr::read_exr(&out).unwrap().0.data;
    assert!(rel_l2(&from_cache, &from_store) < 1e-6);
}

/// One view from a store decodes only the bricks its slice touches (a view down z: the slab
/// of rows near kz = 0), not the whole store, and gives the image of the store read whole.
#[test]
fn a_single_view_decodes_only_the_bricks_it_touches() {
    let dir = scratch("e2e-store-lazy");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "24", "--seed", "5"]);
    let store = dir.join("g.fvrs");
    run_ok(&[
        "prepare",
        s(&vol),
        "--modes",
        "contour",
        "-o",
        s(&store),
        "-q",
    ]);
    let lazy = dir.join("lazy.exr");
    let o = run_ok(&["render", s(&store), "-o", s(&lazy), "--mode", "contour"]);
    let log = stderr(&o);
    assert!(log.contains("only the bricks the views touch"), "{log}");
    let line = log.lines().find(|l| l.contains("decodes of")).unwrap();
    let numbers: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    let (decodes, bricks) = (numbers[1], numbers[2]);
    assert!(decodes > 0 && 2 * decodes < bricks, "a thin slab: {line}");
    // Contours (several bands) read lazily up to fvr::LAZY_VIEWS_BANDS views, and more load
    // the store whole; the first view is the same one.
    let render_views = |count: usize, name: &str| {
        let views = dir.join(format!("{name}.txt"));
        let mut list = String::from("0,0,-1\n");
        for i in 1..count {
            list.push_str(&format!("{},1,0.5\n", i as f64 * 0.01));
        }
        std::fs::write(&views, list).unwrap();
        let out = dir.join(format!("{name}.exr"));
        let args = ["render", s(&store), "-o", s(&out), "--mode", "contour"];
        let o = run_ok(&[&args[..], &["--views", s(&views)]].concat());
        (out, stderr(&o))
    };
    let (_, log) = render_views(fvr::LAZY_VIEWS_BANDS, "many");
    assert!(log.contains("only the bricks the views touch"), "{log}");
    let (whole, log) = render_views(fvr::LAZY_VIEWS_BANDS + 1, "whole");
    assert!(log.contains("decoded into memory"), "{log}");
    let a = fvr_exr::read_exr(&lazy).unwrap().0.data;
    let b = fvr_exr::read_exr(&whole.with_file_name("whole.0000.exr"))
        .unwrap()
        .0
        .data;
    assert!(b.iter().any(|v| *v != 0.0));
    let err = rel_l2(&a, &b);
    assert!(err < 1e-6, "lazy and whole reads differ by {err:e}");
}

/// A render into the cache prepares f16 samples where the bound allows them (draft: half
/// the bytes) and f32 otherwise (balanced); a cached f16 store never serves balanced, while
/// draft is served by what the cache holds.
#[test]
fn the_cache_holds_f16_stores_where_the_bound_allows() {
    let dir = scratch("e2e-store-f16");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "20", "--seed", "6"]);
    let cache = dir.join("cache");
    let render = |quality: &str| {
        let out = dir.join(format!("{quality}.exr"));
        let o = fvr()
            .env("FVR_CACHE", &cache)
            .args(["render", s(&vol), "-o", s(&out), "--quality", quality])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let draft = render("draft");
    assert!(
        draft.contains("prepared") && draft.contains("f16 samples"),
        "{draft}"
    );
    let balanced = render("balanced");
    assert!(
        balanced.contains("prepared") && balanced.contains("f32 samples"),
        "{balanced}"
    );
    let again = render("draft");
    assert!(again.contains("reusing the cached store"), "{again}");
    let stores = fvr_store::list_cache(&cache).unwrap();
    let precisions: Vec<String> = stores
        .iter()
        .filter_map(|e| e.manifest.as_ref().map(|m| m.precision.to_string()))
        .collect();
    assert_eq!(precisions.len(), 2, "{precisions:?}");
    assert!(precisions.contains(&"f16".to_string()) && precisions.contains(&"f32".to_string()));
}

/// Off a terminal, `prepare` reports each stage of the transform as plain lines (here one at
/// every report: `FVR_PROGRESS_INTERVAL=0`), in order, each ending with "done"; a short
/// prepare at the default interval prints none, and `--quiet` none at all. A bad interval is
/// refused.
#[test]
fn prepare_reports_its_stages_in_plain_lines_off_a_terminal() {
    let dir = scratch("e2e-store-progress");
    let vol = dir.join("g.nrrd");
    gaussians_nrrd(&vol, "20x18x16", 3);
    let prepare = |extra: &[&str], interval: Option<&str>| {
        let out = dir.join("p.fvrs");
        let _ = std::fs::remove_file(&out);
        let mut c = fvr();
        c.args([
            "prepare",
            s(&vol),
            "-o",
            s(&out),
            "--modes",
            "contour",
            "--lmax",
            "4",
        ])
        .args(extra);
        if let Some(i) = interval {
            c.env("FVR_PROGRESS_INTERVAL", i);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let in_order = |e: &str, stages: &[&str]| {
        let mut at = 0;
        for st in stages {
            let pct = format!("fvr: {st}: 100 %");
            let done = format!("fvr: {st}: done in ");
            let p = e[at..].find(&pct).map(|i| i + at);
            let d = e[at..].find(&done).map(|i| i + at);
            match (p, d) {
                (Some(p), Some(d)) if p < d => at = d,
                _ => panic!("stage {st:?} not reported in order:\n{e}"),
            }
        }
    };
    let e = prepare(&["--transform", "in-core"], Some("0"));
    // In core, the bricks of this small f32 store are transformed in place (on Linux) and
    // then only checksummed; otherwise encoded and written.
    let in_place = e.contains("the transform wrote the bricks in place");
    assert_eq!(in_place, cfg!(target_os = "linux"), "{e}");
    in_order(
        &e,
        &[
            "transform 1/2: x, y FFTs of 15 band(s)",
            "transform 2/2: z FFTs of 15 band(s)",
            if in_place {
                "checksumming bricks"
            } else {
                "encoding and writing bricks"
            },
        ],
    );
    let e = prepare(&["--transform", "out-of-core"], Some("0"));
    in_order(
        &e,
        &[
            "out-of-core pass 1/2: x, y FFTs of 15 band(s)",
            "out-of-core pass 2/2: z FFTs and bricks of 15 band(s)",
        ],
    );
    let e = prepare(&["--transform", "in-core"], None);
    assert!(
        !e.contains("transform 1/2") && !e.contains("done in"),
        "{e}"
    );
    let e = prepare(&["--transform", "in-core", "--quiet"], Some("0"));
    assert!(!e.contains("transform 1/2"), "{e}");
    // An interval that is not a number of seconds is refused, naming the variable, and
    // nothing is written.
    for bad in ["ten", "-1", "inf", "1e9"] {
        let out = dir.join("bad.fvrs");
        let o = fvr()
            .args(["prepare", s(&vol), "-o", s(&out)])
            .env("FVR_PROGRESS_INTERVAL", bad)
            .output()
            .unwrap();
        let e = stderr(&o);
        assert!(!o.status.success(), "{bad}: {e}");
        assert!(
            e.contains("FVR_PROGRESS_INTERVAL") && e.contains(bad),
            "{bad}: {e}"
        );
        assert!(!out.exists(), "{bad}");
    }
}

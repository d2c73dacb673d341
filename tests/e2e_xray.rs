//! End to end: phantoms written by `fvr phantom`, projected by `fvr render` and
//! `fvr reference`, read back from EXR and compared with exact answers.

mod common;
use common::*;
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_phantom::GaussianMixture;
use std::path::Path;

fn read_y(path: &Path) -> (fvr_exr::Image, Vec<(String, fvr_exr::AttrValue)>) {
    fvr_exr::read_exr(path).expect("EXR reads back")
}

fn attr<'a>(attrs: &'a [(String, fvr_exr::AttrValue)], name: &str) -> &'a fvr_exr::AttrValue {
    &attrs
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("attribute {name} missing"))
        .1
}

/// The oblique view and image size of the closed-form comparisons.
const OBLIQUE_VIEW: [&str; 6] = ["--dir", "1,-2,0.5", "--up", "0,0,1", "--size", "80x70"];

#[test]
fn oblique_gaussians_match_the_closed_form_through_the_cli() {
    let dir = scratch("e2e-gauss");
    let vol = dir.join("g.nrrd");
    phantom(
        &vol,
        "gaussians",
        &[
            "--size",
            "40x44x36",
            "--spacing",
            "1, 1, 1.25",
            "--seed",
            "4",
        ],
    );
    let mix = GaussianMixture::seeded([40, 44, 36], [1.0, 1.0, 1.25], 4);
    // The closed form is the band-limited model's limit for smooth blobs; the reference
    // marches the trilinear model (1e-2 from the closed form here).
    for (cmd, model, bar) in [
        ("render", "band-limited", 1e-4),
        ("reference", "linear", 1e-2),
    ] {
        let out = dir.join(format!("{cmd}.exr"));
        run_ok(
            &[
                &[cmd, s(&vol), "--voxel-model", model, "-o", s(&out)][..],
                &OBLIQUE_VIEW,
                &["--pixel", "1.1", "-q"],
            ]
            .concat(),
        );
        let (img, attrs) = read_y(&out);
        let basis = ViewBasis::new([1.0, -2.0, 0.5], Some([0.0, 0.0, 1.0])).unwrap();
        let grid = ImageGrid::new(80, 70, 1.1).unwrap();
        let want = mix.project(&basis, &grid);
        let err = rel_l2(&img.data, &want);
        eprintln!("{cmd}: relative L2 {err:.2e}");
        assert!(err < bar, "{cmd}: {err}");
        assert_eq!(
            attr(&attrs, "fvrMode"),
            &fvr_exr::AttrValue::Text("xray".into())
        );
        assert_eq!(attr(&attrs, "fvrPixelSize"), &fvr_exr::AttrValue::F64(1.1));
        let f = basis.forward;
        assert_eq!(
            attr(&attrs, "fvrDir"),
            &fvr_exr::AttrValue::V3F([f[0] as f32, f[1] as f32, f[2] as f32])
        );
    }
}

/// A blob in the +x, +y corner seen along −z lands right (r = +x) and top (u = +y).
#[test]
fn image_orientation_follows_the_contract() {
    let dir = scratch("e2e-orient");
    let dims = [24, 20, 16];
    let vol =
        fvr_volume::Volume::from_fn(
            dims,
            [1.0; 3],
            |i, j, _| if i >= 16 && j >= 14 { 1.0 } else { 0.0 },
        )
        .unwrap();
    let path = dir.join("corner.nrrd");
    fvr_volume::nrrd::write(&path, &vol).unwrap();
    let out = dir.join("corner.exr");
    run_ok(&[
        "render",
        s(&path),
        "-o",
        s(&out),
        "--dir",
        "0,0,-1",
        "--size",
        "24x20",
        "--voxel-model",
        "band-limited", // on voxel centres: exactly the column sums
        "-q",
    ]);
    let (img, _) = read_y(&out);
    let at = |c: usize, r: usize| img.data[c + img.width * r];
    // Top-right pixel (row 0 is the top) holds the full column sum 16; bottom-left is empty.
    assert!((at(20, 2) - 16.0).abs() < 1e-3, "{}", at(20, 2));
    assert!(at(3, 17).abs() < 1e-3, "{}", at(3, 17));
    // Along +z the same blob is at the left (r = +z × +y... = −x) and still on top.
    run_ok(&[
        "render",
        s(&path),
        "-o",
        s(&out),
        "--dir",
        "0,0,1",
        "--size",
        "24x20",
        "--voxel-model",
        "band-limited",
        "-q",
    ]);
    let (img, _) = read_y(&out);
    let at = |c: usize, r: usize| img.data[c + img.width * r];
    assert!((at(3, 2) - 16.0).abs() < 1e-3, "{}", at(3, 2));
    assert!(at(20, 2).abs() < 1e-3);
}

#[test]
fn whole_image_sums_to_the_volume_integral() {
    let dir = scratch("e2e-sum");
    let vol_path = dir.join("s.nrrd");
    phantom(
        &vol_path,
        "gaussians",
        &[
            "--size",
            "33x30x27",
            "--spacing",
            "0.9, 1, 1.1",
            "--seed",
            "9",
        ],
    );
    let vol = fvr_volume::open_lps(&vol_path).unwrap();
    let out = dir.join("s.exr");
    run_ok(&[
        "render",
        s(&vol_path),
        "-o",
        s(&out),
        "--dir",
        "0.3,1,-0.6",
        "-q",
    ]);
    let (img, attrs) = read_y(&out);
    let fvr_exr::AttrValue::F64(pixel) = attr(&attrs, "fvrPixelSize") else {
        panic!()
    };
    let sum: f64 = img.data.iter().map(|&v| v as f64).sum::<f64>() * pixel * pixel;
    let rel = (sum - vol.integral()).abs() / vol.integral();
    assert!(rel < 1e-4, "{rel}");
}

#[test]
fn png_preview_and_exr_are_written() {
    let dir = scratch("e2e-png");
    let vol = dir.join("p.nrrd");
    phantom(&vol, "sphere", &["--size", "20"]);
    let out = dir.join("p.exr");
    let png = dir.join("p.png");
    run_ok(&[
        "render",
        s(&vol),
        "-o",
        s(&out),
        "--png",
        s(&png),
        "--interp",
        "linear",
        "--pad",
        "1.5",
        "-q",
    ]);
    let (_, attrs) = read_y(&out);
    assert_eq!(
        attr(&attrs, "fvrInterp"),
        &fvr_exr::AttrValue::Text("linear".into())
    );
    assert_eq!(attr(&attrs, "fvrPad"), &fvr_exr::AttrValue::F64(1.5));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
}

/// An independent reader (PyPI OpenEXR) sees the same pixels and attributes. `.ci/run`
/// installs it and sets FVR_REQUIRE_OPENEXR=1, so there the check cannot be skipped.
#[test]
fn independent_reader_agrees() {
    if !openexr_available() {
        return;
    }
    let dir = scratch("e2e-indep");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "24"]);
    let out = dir.join("g.exr");
    run_ok(&[
        "render",
        s(&vol),
        "-o",
        s(&out),
        "--dir",
        "1,1,1",
        "--size",
        "37x29",
        "-q",
    ]);
    let (img, _) = read_y(&out);
    let raw = dir.join("g.f32");
    std::fs::write(
        &raw,
        img.data
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<u8>>(),
    )
    .unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/check_exr.py");
    let status = std::process::Command::new("python3")
        .arg(&script)
        .arg(&out)
        .args([
            "--expect-raw",
            s(&raw),
            "--width",
            "37",
            "--height",
            "29",
            "--attr",
            "fvrMode=xray",
        ])
        .status()
        .unwrap();
    assert!(status.success(), "check_exr.py rejected {}", out.display());
}

#[test]
fn demo_writes_a_turntable() {
    let dir = scratch("e2e-demo");
    let out = run_ok(&["demo", "--out", s(&dir), "--size", "24", "--views", "3"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.lines().count(), 3, "{stdout}");
    for v in 0..3 {
        for mode in ["xray", "contour"] {
            let exr = dir.join(format!("shepp-logan-{mode}.{v:04}.exr"));
            let (img, attrs) = read_y(&exr);
            assert!(img.data.iter().all(|x| x.is_finite()));
            assert!(img.data.iter().cloned().fold(0.0, f32::max) > 0.0);
            assert_eq!(attr(&attrs, "fvrFrame"), &fvr_exr::AttrValue::I32(v));
            assert_eq!(
                attr(&attrs, "fvrMode"),
                &fvr_exr::AttrValue::Text(mode.into())
            );
            assert!(dir.join(format!("shepp-logan-{mode}.{v:04}.png")).exists());
        }
    }
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("forward FFT"), "{stderr}");
}

/// A turntable writes OUT.0000.exr … in order, each frame's header naming its own view, and the
/// frames match single renders of the same views.
#[test]
fn turntable_sequence_reads_back_in_order() {
    let dir = scratch("e2e-turntable");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "20x22x18", "--seed", "3"]);
    let out = dir.join("turn.exr");
    let png = dir.join("turn.png");
    run_ok(&[
        "render",
        s(&vol),
        "-o",
        s(&out),
        "--png",
        s(&png),
        "--turntable",
        "5",
        "--elevation",
        "20",
        "-q",
    ]);
    let views = fvr_geometry::turntable(5, [0.0, 0.0, 1.0], 20.0).unwrap();
    for (i, v) in views.iter().enumerate() {
        let frame = dir.join(format!("turn.{i:04}.exr"));
        let (img, attrs) = read_y(&frame);
        let f = v.forward;
        assert_eq!(
            attr(&attrs, "fvrDir"),
            &fvr_exr::AttrValue::V3F([f[0] as f32, f[1] as f32, f[2] as f32])
        );
        assert_eq!(attr(&attrs, "fvrFrame"), &fvr_exr::AttrValue::I32(i as i32));
        assert_eq!(attr(&attrs, "fvrFrameCount"), &fvr_exr::AttrValue::I32(5));
        assert!(dir.join(format!("turn.{i:04}.png")).exists());
        let single = dir.join("single.exr");
        let d = format!("{},{},{}", f[0], f[1], f[2]);
        run_ok(&[
            "render",
            s(&vol),
            "-o",
            s(&single),
            "--dir",
            &d,
            "--up",
            "0,0,1",
            "-q",
        ]);
        let (one, _) = read_y(&single);
        let want: Vec<f64> = one.data.iter().map(|&x| x as f64).collect();
        assert!(rel_l2(&img.data, &want) < 1e-5, "frame {i}");
    }
    assert!(!dir.join("turn.0005.exr").exists());
    // A views file gives the same kind of sequence.
    let list = dir.join("views.txt");
    std::fs::write(&list, "# two views\n0,0,-1\n1,0,0,0,0,1\n").unwrap();
    let seq = dir.join("list.exr");
    run_ok(&["render", s(&vol), "-o", s(&seq), "--views", s(&list), "-q"]);
    let (_, a1) = read_y(&dir.join("list.0001.exr"));
    assert_eq!(
        attr(&a1, "fvrDir"),
        &fvr_exr::AttrValue::V3F([1.0, 0.0, 0.0])
    );
    assert_eq!(
        attr(&a1, "fvrUp"),
        &fvr_exr::AttrValue::V3F([0.0, 0.0, 1.0])
    );
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "0,0,-1\n1,2\n").unwrap();
    let o = run(&["render", s(&vol), "-o", s(&seq), "--views", s(&bad)]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("bad.txt") && e.contains("line 2"),
        "{e}"
    );
}

#[test]
fn depth_cue_with_zero_slope_is_plain_xray() {
    let dir = scratch("e2e-depthcue");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "24", "--seed", "2"]);
    let plain = dir.join("plain.exr");
    let cued = dir.join("cued.exr");
    let sloped = dir.join("sloped.exr");
    run_ok(&[
        "render",
        s(&vol),
        "-o",
        s(&plain),
        "--dir",
        "1,0.5,0.2",
        "-q",
    ]);
    run_ok(&[
        "render",
        s(&vol),
        "-o",
        s(&cued),
        "--dir",
        "1,0.5,0.2",
        "--depth-cue",
        "1,0",
        "-q",
    ]);
    run_ok(&[
        "render",
        s(&vol),
        "-o",
        s(&sloped),
        "--dir",
        "1,0.5,0.2",
        "--depth-cue",
        "1,-0.05",
        "-q",
    ]);
    let (p, _) = read_y(&plain);
    let (c, attrs) = read_y(&cued);
    let (sl, _) = read_y(&sloped);
    let want: Vec<f64> = p.data.iter().map(|&v| v as f64).collect();
    assert!(rel_l2(&c.data, &want) < 1e-6);
    assert!(
        rel_l2(&sl.data, &want) > 1e-3,
        "the slope changes the image"
    );
    assert_eq!(
        attr(&attrs, "fvrDepthCue"),
        &fvr_exr::AttrValue::V2F([1.0, 0.0])
    );
    let o = run(&[
        "render",
        s(&vol),
        "-o",
        s(&plain),
        "--mode",
        "contour",
        "--depth-cue",
        "1,1",
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("xray only"));
}

/// `tools/ab_bench.py` (the A/B driver BENCHMARKS.md's comparisons run) alternates the two
/// binaries ABBA over its rounds, runs every case with both, and tabulates them; a malformed
/// case is refused.
#[test]
fn ab_bench_alternates_the_binaries() {
    let dir = scratch("e2e-ab-bench");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/ab_bench.py");
    let bin = env!("CARGO_BIN_EXE_fvr");
    let json = dir.join("runs.json");
    let out = std::process::Command::new("python3")
        .arg(&script)
        .args([
            bin,
            bin,
            "--rounds",
            "2",
            "--views",
            "2",
            "--json-out",
            s(&json),
        ])
        .args([
            "--case",
            "tiny=--phantom shepp-logan --phantom-size 16 --interp es:4",
        ])
        .env("FVR_CACHE", dir.join("cache"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.lines().any(|l| l.starts_with("| tiny | ")), "{table}");
    let runs: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let order: Vec<(u64, &str)> = runs
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["round"].as_u64().unwrap(), r["binary"].as_str().unwrap()))
        .collect();
    assert_eq!(order, [(0, "A"), (0, "B"), (1, "B"), (1, "A")]);
    for r in runs.as_array().unwrap() {
        let j = &r["json"];
        assert_eq!(j["views"], 2, "{j}");
        assert!(j["write_ms"].is_null(), "views back to back: {j}");
        assert!(j["ms_per_view"].as_f64().unwrap() > 0.0, "{j}");
    }
    let bad = std::process::Command::new("python3")
        .arg(&script)
        .args([bin, bin, "--case", "no-args"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(stderr(&bad).contains("LABEL=ARGS"), "{}", stderr(&bad));
}

/// `tools/bench_prepare.sh` (ISSUE 13's prepare-against-FFT table) alternates the binaries
/// order round by round and reads each prepare's own split from its stderr: one real fvr on a
/// 16³ volume and a stand-in whose report is known, against a stand-in yardstick.
#[cfg(unix)]
#[test]
fn bench_prepare_alternates_and_reads_the_split() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("e2e-bench-prepare");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/bench_prepare.sh");
    let executable = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
        p
    };
    let yard = executable("yard", "echo 'median 0.250 s'");
    let known = executable(
        "known-fvr",
        "echo 'fvr: prepared 1 band(s) of 16x16x16 (padded 32x32x32) in-core: 1.25 s, 1 \
         Mvoxel/s (hash 0.00 s, transform 0.50 s, bricks 0.25 s, fsync 0.50 s)' >&2",
    );
    let bin = env!("CARGO_BIN_EXE_fvr");
    let out = std::process::Command::new("bash")
        .arg(&script)
        .args(["2", bin, s(&known)])
        .env("BENCH_SIZE", "16")
        .env("BENCH_DIR", &dir)
        .env("YARDSTICK", &yard)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<Vec<&str>> = table
        .lines()
        .filter(|l| l.starts_with("| 1 ") || l.starts_with("| 2 "))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    let runs: Vec<(&str, &str)> = rows.iter().map(|r| (r[1], r[2])).collect();
    let known_name = s(&known);
    assert_eq!(
        runs.iter().map(|r| r.1).collect::<Vec<_>>(),
        [
            "rustfft_3d 32",
            bin,
            known_name,
            "rustfft_3d 32",
            known_name,
            bin
        ],
        "{table}"
    );
    for r in &rows {
        if r[2] == known_name {
            assert_eq!(&r[3..6], ["1.25", "0.50 / 0.25 / 0.50", "5.00"], "{table}");
        } else if r[2] == bin {
            let split: Vec<f64> = r[4].split(" / ").map(|x| x.parse().unwrap()).collect();
            assert_eq!(split.len(), 3, "{table}");
            let (total, ratio): (f64, f64) = (r[3].parse().unwrap(), r[5].parse().unwrap());
            assert!((ratio - total / 0.25).abs() <= 0.006, "{table}");
        } else {
            assert_eq!(r[3], "0.250", "{table}");
        }
    }
    assert!(dir.join("g16.fvol").exists());
    assert!(!dir.join("t.fvrs").exists(), "the last store is removed");
}

/// `fvr bench --views-file` times exactly the file's views and reports the keys the issue names.
#[test]
fn bench_times_the_views_of_a_file() {
    let dir = scratch("bench_views_file");
    let views = dir.join("gantry.txt");
    // Three gantry angles of a parallel-beam projector rotating about +y.
    std::fs::write(
        &views,
        "# dx,dy,dz,ux,uy,uz\n0,0,-1,0,1,0\n-0.6018150232,0,-0.7986355100,0,1,0\n-1,0,0,0,1,0\n",
    )
    .unwrap();
    let args = [
        "bench",
        "--phantom",
        "gaussians",
        "--phantom-size",
        "48",
        "--views-file",
        views.to_str().unwrap(),
        "--exr-compression",
        "none",
        "--voxel-model",
        "band-limited",
        "--json",
    ];
    let out = run_ok(&args);
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["views"], 3, "{j}");
    assert_eq!(j["views_file"], views.to_str().unwrap());
    let ms = j["ms_per_view"].as_f64().unwrap();
    assert!(ms > 0.0 && j["write_ms"].as_f64().unwrap() > 0.0, "{j}");
    assert!((j["fps"].as_f64().unwrap() - 1000.0 / ms).abs() < 1e-9 * j["fps"].as_f64().unwrap());
    // The default kernel at pad 2 against the mixture's closed-form projection of each view
    // (4e-7 here; at 24³ the phantom's Gaussians are too narrow for the voxel grid: 2e-3).
    let err = j["rel_l2"].as_f64().unwrap();
    assert!(err < 1e-5, "rel L2 {err}");

    // --no-write times the same views back to back: nothing written, and the JSON says so
    // (no write time, no compression); it refuses a compression it would not use.
    let mut quiet: Vec<&str> = args
        .iter()
        .copied()
        .filter(|&s| s != "--exr-compression" && s != "none")
        .collect();
    quiet.push("--no-write");
    let out = run_ok(&quiet);
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["views"], 3, "{j}");
    assert!(
        j["write_ms"].is_null() && j["exr_compression"].is_null(),
        "{j}"
    );
    assert!(j["ms_per_view"].as_f64().unwrap() > 0.0, "{j}");
    assert!((j["rel_l2"].as_f64().unwrap() - err).abs() < 1e-9, "{j}");
    let out = run(&[&args[..], &["--no-write"]].concat());
    assert!(!out.status.success());
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(
        msg.contains("--no-write") && msg.contains("--exr-compression"),
        "{msg}"
    );

    // A missing file is an error naming it; a count and a file together are refused.
    let missing = dir.join("none.txt");
    let mut bad = args.to_vec();
    bad[6] = missing.to_str().unwrap();
    let out = run(&bad);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("none.txt") && err.contains("views file"),
        "{err}"
    );
    let mut both = args.to_vec();
    both.extend(["--views", "4"]);
    assert!(!run(&both).status.success());
}

/// `--quality` picks a kernel and pad, says so on stderr and in the header, and keeps its
/// bound against the closed form (an independent reference) with the image integral within
/// 1e-3; `--max-error` below the f32 floor, a bound with an explicit kernel, and a store that
/// cannot honour the request are refused.
#[test]
fn named_settings_keep_their_bounds_and_refuse_what_they_cannot_give() {
    let dir = scratch("e2e-quality");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "40x44x36", "--seed", "4"]);
    let mix = GaussianMixture::seeded([40, 44, 36], [1.0; 3], 4);
    let basis = ViewBasis::new([1.0, -2.0, 0.5], Some([0.0, 0.0, 1.0])).unwrap();
    let grid = ImageGrid::new(80, 70, 1.0).unwrap();
    let want = mix.project(&basis, &grid);
    let want_sum: f64 = want.iter().sum();
    let mut kernels = Vec::new();
    for (quality, bound) in [("draft", 2e-2), ("balanced", 1e-3), ("exact", 1e-5)] {
        let out = dir.join(format!("{quality}.exr"));
        let o = run_ok(
            &[
                &["render", s(&vol), "-o", s(&out)][..],
                &OBLIQUE_VIEW,
                &[
                    "--pixel",
                    "1",
                    "--voxel-model",
                    "band-limited",
                    "--no-cache",
                ],
                &["--quality", quality],
            ]
            .concat(),
        );
        let log = String::from_utf8_lossy(&o.stderr);
        assert!(
            log.contains("predicted error") && log.contains("bound"),
            "{log}"
        );
        let (img, attrs) = read_y(&out);
        let err = rel_l2(&img.data, &want);
        let sum: f64 = img.data.iter().map(|&v| v as f64).sum();
        eprintln!(
            "{quality}: {err:.2e}, integral {:+.1e}",
            sum / want_sum - 1.0
        );
        assert!(err <= bound, "{quality}: {err:.2e} over {bound:e}");
        assert!(
            (sum / want_sum - 1.0).abs() <= 1e-3,
            "{quality}: integral {sum} vs {want_sum}"
        );
        let fvr_exr::AttrValue::Text(interp) = attr(&attrs, "fvrInterp") else {
            panic!("fvrInterp is text")
        };
        assert!(
            log.contains(&format!("kernel {interp}")),
            "{log} / {interp}"
        );
        kernels.push(interp.clone());
    }
    // The named settings are distinct points: exact takes a wider kernel than draft.
    assert_ne!(
        kernels[0], kernels[2],
        "draft and exact chose the same kernel"
    );
    let refused = |args: &[&str], need: &str| {
        let o = run(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(need), "{args:?}: {err}");
    };
    let out = dir.join("x.exr");
    let base = ["render", s(&vol), "-o", s(&out), "-q"];
    refused(
        &[&base[..], &["--max-error", "1e-9"]].concat(),
        "below what f32 spectra hold",
    );
    refused(&[&base[..], &["--max-error=-1"]].concat(), "positive");
    refused(
        &[&base[..], &["--quality", "draft", "--interp", "es:4"]].concat(),
        "cannot be used with",
    );
    // A store made at pad 1.5 with es:5 (draft's own setting) gives draft but not 1e-3, nor
    // another pad than its own.
    let store = dir.join("g.fvrs");
    run_ok(&[
        "prepare",
        s(&vol),
        "-o",
        s(&store),
        "--interp",
        "es:5",
        "--pad",
        "1.5",
        "-q",
    ]);
    let from_store = ["render", s(&store), "-o", s(&out), "-q"];
    refused(
        &[&from_store[..], &["--quality", "balanced"]].concat(),
        "cannot give",
    );
    refused(
        &[&from_store[..], &["--pad", "2"]].concat(),
        "--pad 2 cannot be honoured",
    );
    run_ok(&[&from_store[..], &["--quality", "draft"]].concat());
    // prepare with a bound writes f16 samples only where the bound keeps them (quality.rs,
    // F16_SETTINGS): draft's cell keeps 2e-2 with f16 (predicted 3.6e-3), so draft writes
    // f16, and a render from that store gives draft but refuses balanced; exact's cell does
    // not keep 1e-5 with f16, so exact writes f32 and refuses f16.
    let half = dir.join("h.fvrs");
    let o = run_ok(&["prepare", s(&vol), "-o", s(&half), "--quality", "draft"]);
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(log.contains("f16 precision"), "{log}");
    let from_half = ["render", s(&half), "-o", s(&out), "-q"];
    run_ok(&[&from_half[..], &["--quality", "draft"]].concat());
    refused(
        &[&from_half[..], &["--quality", "balanced"]].concat(),
        "holds f16 samples",
    );
    let o = run_ok(&["prepare", s(&vol), "-o", s(&half), "--quality", "exact"]);
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(log.contains("f32 precision"), "{log}");
    for quality in ["balanced", "exact"] {
        refused(
            &[
                "prepare",
                s(&vol),
                "-o",
                s(&half),
                "--quality",
                quality,
                "--precision",
                "f16",
            ],
            "cannot then keep the bound",
        );
    }
    // The default store (es:7 at pad 2) gives every named setting.
    let exact = dir.join("e.fvrs");
    run_ok(&["prepare", s(&vol), "-o", s(&exact), "-q"]);
    run_ok(&[
        "render",
        s(&exact),
        "-o",
        s(&out),
        "-q",
        "--quality",
        "exact",
    ]);
}

//! Bad input: a clear error naming the problem, a non-zero exit, no panic, and no output file.

mod common;
use common::*;
use std::path::Path;

fn assert_fails(args: &[&str], needle: &str, out: &Path) {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "fvr {args:?} succeeded");
    assert!(!err.contains("panicked"), "fvr {args:?} panicked:\n{err}");
    assert!(
        err.to_lowercase().contains(&needle.to_lowercase()),
        "fvr {args:?}: expected {needle:?} in:\n{err}"
    );
    assert!(!out.exists(), "fvr {args:?} left {} behind", out.display());
    let stray: Vec<_> = std::fs::read_dir(out.parent().unwrap())
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(stray.is_empty(), "temporary files left: {stray:?}");
}

fn write_nrrd(path: &Path, header: &str, payload: &[u8]) {
    let mut bytes = header.as_bytes().to_vec();
    bytes.extend_from_slice(payload);
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn bad_inputs_fail_cleanly() {
    let dir = scratch("e2e-errors");
    let out = dir.join("out.exr");
    let o = s(&out);

    let missing = dir.join("missing.nrrd");
    assert_fails(&["render", s(&missing), "-o", o], "missing.nrrd", &out);

    let truncated = dir.join("truncated.nrrd");
    write_nrrd(
        &truncated,
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 4 4 4\nencoding: raw\nendian: little\n\n",
        &[0u8; 100],
    );
    assert_fails(&["render", s(&truncated), "-o", o], "truncated.nrrd", &out);

    let huge = dir.join("huge.nrrd");
    write_nrrd(
        &huge,
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\nendian: little\n\n",
        &[0u8; 64],
    );
    assert_fails(&["render", s(&huge), "-o", o], "huge.nrrd", &out);

    let unknown = dir.join("unknown.nrrd");
    write_nrrd(
        &unknown,
        "NRRD0004\ntype: quaternion\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nendian: little\n\n",
        &[0u8; 64],
    );
    assert_fails(&["render", s(&unknown), "-o", o], "quaternion", &out);

    let good = dir.join("good.nrrd");
    phantom(&good, "sphere", &["--size", "8"]);
    assert_fails(
        &["render", s(&good), "-o", o, "--dir", "0,0,0"],
        "direction",
        &out,
    );
    assert_fails(&["render", s(&good), "-o", o, "--up", "0,0,0"], "up", &out);
    assert_fails(&["render", s(&good), "-o", o, "--pad", "0.5"], "pad", &out);
    assert_fails(
        &["render", s(&good), "-o", o, "--interp", "cubicx"],
        "interp",
        &out,
    );
    assert_fails(
        &["render", s(&good), "-o", o, "--size", "0x4"],
        "size",
        &out,
    );
    assert_fails(
        &["reference", s(&good), "-o", o, "--dir", "0,0,0"],
        "direction",
        &out,
    );
    let nodir = dir.join("no/such/dir/out.exr");
    assert_fails(
        &["render", s(&good), "-o", s(&nodir)],
        "does not exist",
        &nodir,
    );
}

/// A scratch directory holding an 8³ Gaussians volume, and the EXR and store paths a failing
/// command must leave absent.
struct Case {
    vol: std::path::PathBuf,
    out: std::path::PathBuf,
    store: std::path::PathBuf,
}

impl Case {
    fn new(name: &str) -> Case {
        let dir = scratch(name);
        let vol = dir.join("v.nrrd");
        gaussians_nrrd(&vol, "8", 1);
        Case {
            vol,
            out: dir.join("out.exr"),
            store: dir.join("out.fvrs"),
        }
    }

    /// The volume, EXR and store paths as arguments.
    fn strs(&self) -> (&str, &str, &str) {
        (s(&self.vol), s(&self.out), s(&self.store))
    }
}

/// `--k` beyond 1000 is refused with the same message by every command that takes it.
#[test]
fn contour_sharpness_is_bounded_everywhere() {
    let c = Case::new("e2e-errors-k");
    let (out, store) = (c.out.clone(), c.store.clone());
    let (vol, out_s, store_s) = c.strs();
    let need = "--k must be at most 1000, got 1001";
    let k = ["--k", "1001"];
    let render = [&["render", vol, "--mode", "contour", "-o", out_s][..], &k].concat();
    assert_fails(&render, need, &out);
    let bench = [
        &["bench", "--phantom", "gaussians", "--phantom-size", "8"][..],
        &["--mode", "contour"],
        &k,
    ]
    .concat();
    assert_fails(&bench, need, &out);
    assert_fails(&[&["coeffs"][..], &k].concat(), need, &out);
    let prepare = [
        &["prepare", vol, "--modes", "contour", "-o", store_s][..],
        &k,
    ]
    .concat();
    assert_fails(&prepare, need, &store);
}

/// A mode flag that none of the modes asked for reads is refused, naming the flag and the
/// modes that read it, and nothing is written: `--k` with X-ray, `--lmax` with X-ray,
/// `--light` with contours, `--gradient` for an X-ray store, `--depth-cue` with shading. A
/// flag one of several modes reads is kept (the layered render of `xray,contour` with `--k`).
#[test]
fn a_mode_flag_no_mode_reads_is_refused() {
    let c = Case::new("e2e-errors-unread");
    let (out, store) = (c.out.clone(), c.store.clone());
    let (vol, out_s, store_s) = c.strs();
    let render = |extra: &[&'static str]| -> Vec<&str> {
        [&["render", vol, "-o", out_s][..], extra].concat()
    };
    assert_fails(
        &render(&["--mode", "xray", "--k", "4"]),
        "--k applies to --mode contour only",
        &out,
    );
    assert_fails(
        &render(&["--lmax", "4"]),
        "--lmax/--tolerance applies to --mode contour or shaded only",
        &out,
    );
    assert_fails(
        &render(&["--mode", "contour", "--light", "1,0,0"]),
        "--light applies to --mode shaded only",
        &out,
    );
    assert_fails(
        &render(&["--mode", "shaded", "--depth-cue", "1,0.5"]),
        "--depth-cue applies to --mode xray only",
        &out,
    );
    let bench = ["bench", "--phantom", "gaussians", "--phantom-size", "8"];
    assert_fails(
        &[&bench[..], &["--mode", "xray", "--sh-window", "fejer"]].concat(),
        "--sh-window applies to --mode contour or shaded only",
        &out,
    );
    assert_fails(
        &[
            "prepare",
            vol,
            "--modes",
            "xray",
            "--gradient",
            "sobel",
            "-o",
            store_s,
        ],
        "--gradient applies to --modes contour or shaded only",
        &store,
    );
    let o = run(&render(&[
        "--mode",
        "xray,contour",
        "--k",
        "4",
        "--lmax",
        "2",
        "-q",
    ]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.exists());
}

/// Output into a pipe its reader has closed (`fvr info … | head`) ends the process quietly,
/// not with a panic about a failed write to stdout.
#[test]
fn a_closed_stdout_pipe_is_not_a_panic() {
    let dir = scratch("e2e-errors-pipe");
    let vol = dir.join("v.nrrd");
    gaussians_nrrd(&vol, "8", 1);
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = fvr()
        .args(["info", "--json", s(&vol)])
        .stdout(writer)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.status.success());
}

/// ISSUE 14 findings 1, 5 and 6 through the binary: a NaN voxel is refused by `render`,
/// `prepare` and `ingest` (exit 1, the file and the voxel named, no output), described by
/// `info`, and replaced with `--nan-as`, giving a finite image; a header's data file outside
/// its folder needs `--allow-external-data`; a standard's fallback is applied with a warning.
#[test]
fn nan_voxels_external_data_and_fallbacks_through_the_cli() {
    let dir = scratch("e2e-nan");
    let out = dir.join("out.exr");
    let o = s(&out);
    let mut payload = Vec::new();
    for i in 0..16 * 16 * 16 {
        let v: f32 = if i == 16 * 16 * 7 + 16 * 5 + 3 {
            f32::NAN
        } else {
            1.0
        };
        payload.extend_from_slice(&v.to_le_bytes());
    }
    let nan = dir.join("nan.nrrd");
    let head =
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 16 16 16\nencoding: raw\nendian: little\n";
    write_nrrd(&nan, &format!("{head}\n"), &payload);
    for args in [
        vec!["render", s(&nan), "-o", o, "--no-cache"],
        vec!["render", s(&nan), "-o", o],
        vec!["prepare", s(&nan), "-o", o],
        vec!["ingest", s(&nan), "-o", o],
        vec!["reference", s(&nan), "-o", o],
    ] {
        assert_fails(&args, "1 non-finite sample", &out);
        assert_fails(&args, "voxel (3, 5, 7)", &out);
    }
    let info = run_ok(&["info", s(&nan), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(j["non_finite"]["count"], 1);
    assert_eq!(j["non_finite"]["first_voxel"], serde_json::json!([3, 5, 7]));
    let r = run_ok(&["render", s(&nan), "-o", o, "--no-cache", "--nan-as", "0"]);
    assert!(String::from_utf8_lossy(&r.stderr).contains("replaced by 0"));
    let (img, _) = fvr_exr::read_exr(&out).unwrap();
    assert!(img.data.iter().all(|v| v.is_finite()));
    assert!(img.data.iter().any(|&v| v > 1.0));
    std::fs::remove_file(&out).unwrap();

    // A detached header pointing out of its folder.
    std::fs::create_dir(dir.join("scan")).unwrap();
    std::fs::write(dir.join("data.raw"), &payload).unwrap();
    let nhdr = dir.join("scan/h.nhdr");
    std::fs::write(&nhdr, format!("{head}data file: ../data.raw\n\n")).unwrap();
    assert_fails(
        &["render", s(&nhdr), "-o", o, "--no-cache"],
        "outside the header's folder",
        &out,
    );
    assert_fails(&["info", s(&nhdr)], "outside the header's folder", &out);
    let r = run_ok(&[
        "render",
        s(&nhdr),
        "-o",
        o,
        "--no-cache",
        "--allow-external-data",
        "--nan-as",
        "0",
    ]);
    assert!(r.status.success());
    std::fs::remove_file(&out).unwrap();

    // NRRD's own fallback for a NaN spacing: applied, and said by render and info.
    let ones: Vec<u8> = (0..8 * 8 * 8).flat_map(|_| 1f32.to_le_bytes()).collect();
    let nsp = dir.join("nanspacing.nrrd");
    write_nrrd(
        &nsp,
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 8 8 8\nspacings: nan 1 1\nencoding: raw\nendian: little\n\n",
        &ones,
    );
    let r = run_ok(&["render", s(&nsp), "-o", o, "--no-cache"]);
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("warning"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let info = run_ok(&["info", s(&nsp)]);
    assert!(String::from_utf8_lossy(&info.stdout).contains("unknown spacing"));
}

/// ISSUE 14 item 1: finite voxels of 1e36, whose transform overflows f32 (the spectrum's
/// origin is their sum, 4e39), render the image of those values — through a cached store
/// and without one — equal to 1e36 times the image of ones; `info` on the store states the
/// scale. (Before, the image was NaN and refused.)
#[test]
fn values_whose_transform_overflows_f32_render_scaled_and_exact() {
    let dir = scratch("e2e-scaled-values");
    let header =
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 16 16 16\nencoding: raw\nendian: little\n\n";
    let volume = |name: &str, v: f32| {
        let path = dir.join(name);
        let payload: Vec<u8> = (0..16 * 16 * 16).flat_map(|_| v.to_le_bytes()).collect();
        write_nrrd(&path, header, &payload);
        path
    };
    let ones = volume("ones.nrrd", 1.0);
    let big = volume("big.nrrd", 1e36);
    let cache = dir.join("cache");
    let image = |input: &Path, name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec!["render", s(input), "-o", s(&out), "--dir", "0.3,-0.5,0.8"];
        args.extend_from_slice(extra);
        let r = fvr().env("FVR_CACHE", &cache).args(&args).output().unwrap();
        assert!(r.status.success(), "{args:?}: {}", stderr(&r));
        fvr_exr::read_exr(&out).unwrap().0.data
    };
    let want: Vec<f32> = image(&ones, "ones.exr", &["--no-cache"])
        .iter()
        .map(|&v| (v as f64 * 1e36f32 as f64) as f32)
        .collect();
    assert!(want.iter().any(|v| *v > 1e36));
    for (name, extra) in [("mem.exr", vec!["--no-cache"]), ("cached.exr", vec![])] {
        let got = image(&big, name, &extra);
        let err = fvr_testkit::rel_l2(&got, &want);
        assert!(err < 1e-6, "{name}: {err:e}");
    }
    let store = std::fs::read_dir(&cache)
        .unwrap()
        .map(|e| e.unwrap().path())
        // Not a lock or temporary file (hidden names) beside it.
        .find(|p| {
            p.extension().is_some_and(|e| e == "fvrs")
                && !p.file_name().unwrap().to_string_lossy().starts_with('.')
        })
        .expect("a cached store");
    let info = String::from_utf8_lossy(&run_ok(&["info", s(&store)]).stdout).to_string();
    // Version 4: fvr records the source; a scaled store holds its exponent.
    assert!(info.contains("format_version: 4"), "{info}");
    assert!(info.contains("big.nrrd"), "the source is named: {info}");
    assert!(!info.contains("value_exponent: 0"), "{info}");
}

/// ISSUE 14 finding 1's overflow case: finite voxels of 3e38, whose line integrals (the
/// image's own values) exceed f32, scaled or not. The image would hold ±Inf: refused with
/// exit 1 and nothing written, never a NaN EXR.
#[test]
fn values_that_overflow_f32_give_an_error_not_a_nan_image() {
    let dir = scratch("e2e-overflow");
    let out = dir.join("out.exr");
    let payload: Vec<u8> = (0..16 * 16 * 16)
        .flat_map(|_| 3e38f32.to_le_bytes())
        .collect();
    let big = dir.join("big.nrrd");
    write_nrrd(
        &big,
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 16 16 16\nencoding: raw\nendian: little\n\n",
        &payload,
    );
    for args in [
        vec!["render", s(&big), "-o", s(&out), "--no-cache"],
        vec!["reference", s(&big), "-o", s(&out)],
    ] {
        assert_fails(&args, "NaN or ±Inf", &out);
    }
}

/// A write that fails midway (here a file-size limit, as a full disk would) is an error naming
/// the output file, and leaves neither it nor a temporary file behind.
#[cfg(unix)]
#[test]
fn a_write_that_fails_midway_names_the_output_and_leaves_nothing() {
    let dir = scratch("e2e-write-fails");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "24", "--seed", "5"]);
    let store = dir.join("g.fvrs");
    // `ulimit -f 64`: writes past 32 KiB fail with EFBIG; SIGXFSZ ignored so the write
    // returns the error instead of killing the process.
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 64; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_fvr"))
        .args(["prepare", s(&vol), "--modes", "xray", "-o", s(&store), "-q"])
        .env("FVR_CACHE", dir.join("cache"))
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(s(&store)),
        "the error does not name the output: {err}"
    );
    assert!(!err.contains("(store"), "{err}");
    assert_eq!(err.matches("File too large").count(), 1, "said once: {err}");
    assert!(!store.exists());
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "g.nrrd")
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

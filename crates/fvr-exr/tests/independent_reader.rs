//! Cross-check with independent readers: the reference OpenEXR library (via
//! `tools/check_exr.py` and the PyPI `OpenEXR` module) and, when installed,
//! OpenImageIO's `iinfo`.
//!
//! Without `python3` + `OpenEXR` + `numpy` the OpenEXR checks print a skip
//! message and pass, unless `FVR_REQUIRE_OPENEXR=1`, in which case they fail.
//! The `iinfo` check runs only when `iinfo` is on the `PATH`.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{write_raw_f32, Rng, TestDir};
use fvr_exr::{read_exr, write_exr, AttrValue, Compression, Image};

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/check_exr.py")
}

/// Whether the OpenEXR checks can run; panics when they cannot but
/// `FVR_REQUIRE_OPENEXR=1` demands them.
fn openexr_available(test: &str) -> bool {
    let probe = Command::new("python3")
        .args(["-c", "import OpenEXR, numpy; OpenEXR.File"])
        .output();
    let reason = match probe {
        Ok(out) if out.status.success() => return true,
        Ok(out) => format!(
            "`python3 -c \"import OpenEXR, numpy; OpenEXR.File\"` failed: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
                .trim()
        ),
        Err(e) => format!("cannot run python3: {e}"),
    };
    if std::env::var("FVR_REQUIRE_OPENEXR").as_deref() == Ok("1") {
        panic!("{test}: FVR_REQUIRE_OPENEXR=1 but {reason} (pip install 'OpenEXR>=3.3' numpy)");
    }
    skip(&format!(
        "{test}: {reason}; install with `pip install 'OpenEXR>=3.3' numpy`"
    ));
    false
}

/// Prints a skip notice that the test harness does not capture, so that it
/// shows in every `cargo test` log.
fn skip(message: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED {message}");
}

fn check_exr(exr: &Path, raw: &Path, image: &Image, extra: &[String]) -> Output {
    Command::new("python3")
        .arg(script())
        .arg(exr)
        .arg("--expect-raw")
        .arg(raw)
        .args(["--width", &image.width.to_string()])
        .args(["--height", &image.height.to_string()])
        .args(extra)
        .output()
        .expect("run python3 tools/check_exr.py")
}

fn assert_ok(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "check_exr.py failed for {what} ({}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn attributes() -> Vec<(String, AttrValue)> {
    [
        ("fvrDir", AttrValue::V3F([0.0, 0.6, -0.8])),
        ("fvrMode", AttrValue::Text("mip".into())),
        ("fvrNote", AttrValue::Text("café θ=30°".into())),
        ("fvrScale", AttrValue::F32(0.1)),
        ("fvrDouble", AttrValue::F64(0.1)),
        ("fvrSeed", AttrValue::I32(-42)),
        ("fvrDims", AttrValue::V3I([64, 32, 16])),
        ("fvrSize", AttrValue::V2I([61, 37])),
        ("fvrCenter", AttrValue::V2F([0.5, -0.25])),
        (
            "fvrRot",
            AttrValue::M33F([0., -1., 0., 1., 0., 0., 0., 0., 1.]),
        ),
        (
            "fvrXform",
            AttrValue::M44F(std::array::from_fn(|i| i as f32 * 0.5)),
        ),
    ]
    .into_iter()
    .map(|(n, v)| (n.to_string(), v))
    .collect()
}

/// The `--attr` arguments matching [`attributes`], with types.
fn attribute_args() -> Vec<String> {
    [
        "fvrDir:v3f=0,0.6,-0.8",
        "fvrMode:string=mip",
        "fvrNote:string=café θ=30°",
        "fvrScale:float=0.1",
        "fvrDouble:double=0.1",
        "fvrSeed:int=-42",
        "fvrDims:v3i=64,32,16",
        "fvrSize:v2i=61,37",
        "fvrCenter:v2f=0.5,-0.25",
        "fvrRot:m33f=0,-1,0,1,0,0,0,0,1",
        "fvrXform:m44f=0 0.5 1 1.5 2 2.5 3 3.5 4 4.5 5 5.5 6 6.5 7 7.5",
    ]
    .iter()
    .flat_map(|a| ["--attr".to_string(), a.to_string()])
    .collect()
}

fn smooth_image(width: usize, height: usize) -> Image {
    Image::from_fn(width, height, |x, y| {
        let (fx, fy) = (x as f32 / width as f32, y as f32 / height as f32);
        8.0 * (fx * 5.0).sin() * (fy * 3.0).cos() + 2.0 * fx - 1.0
    })
}

#[test]
fn reference_openexr_reads_every_compression() {
    if !openexr_available("reference_openexr_reads_every_compression") {
        return;
    }
    let dir = TestDir::new("independent");
    let attrs = attributes();
    let mut rng = Rng::new(7);
    let random = Image::from_fn(257, 129, |_, _| rng.any_non_nan_f32());
    let smooth = smooth_image(61, 37);
    // DWA: within 1 % of the signal's peak.
    let max = smooth.data.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let dwa_tolerance = (0.01 * max).to_string();

    for c in Compression::ALL {
        let name = c.name();
        let compression = ["--compression".to_string(), name.to_string()];
        for (label, image) in [("random", &random), ("smooth", &smooth)] {
            // Arbitrary bit patterns for the lossless methods, a smooth
            // image for the lossy ones.
            if (label == "random") != c.is_lossless() {
                continue;
            }
            let exr = dir.join(format!("{label}-{name}.exr"));
            write_exr(&exr, image, &attrs, c).unwrap();
            let raw = dir.join(format!("{label}-{name}.f32"));
            write_raw_f32(&raw, &image.data);
            let mut args = attribute_args();
            args.extend(compression.iter().cloned());
            if c.is_lossless() {
                // Bit-exact against what was written.
                assert_ok(
                    &check_exr(&exr, &raw, image, &args),
                    &format!("{label} {name}"),
                );
                continue;
            }
            // Lossy: within the documented error of the original ...
            let tolerance = match c {
                Compression::Pxr24 => ["--max-rel-error", "1.5259e-5"],
                _ => ["--max-abs-error", dwa_tolerance.as_str()],
            };
            args.extend(tolerance.iter().map(|s| s.to_string()));
            assert_ok(
                &check_exr(&exr, &raw, image, &args),
                &format!("{label} {name}"),
            );
            // ... and decoded like fvr_exr decodes it (bit-exact for PXR24;
            // DWA decoders may differ by a few half ULPs).
            let (ours, _) = read_exr(&exr).unwrap();
            let decoded = dir.join(format!("{label}-{name}-decoded.f32"));
            write_raw_f32(&decoded, &ours.data);
            let mut args = compression.to_vec();
            if c != Compression::Pxr24 {
                args.extend(
                    ["--max-abs-error", "0.0001", "--max-rel-error", "0.002"].map(String::from),
                );
            }
            assert_ok(
                &check_exr(&exr, &decoded, image, &args),
                &format!("{label} {name} vs fvr_exr decoding"),
            );
        }
    }
}

#[test]
fn checker_reports_mismatches() {
    if !openexr_available("checker_reports_mismatches") {
        return;
    }
    let dir = TestDir::new("independent-mismatch");
    let image = smooth_image(9, 5);
    let exr = dir.join("m.exr");
    write_exr(&exr, &image, &attributes(), Compression::Zip).unwrap();

    let mut wrong = image.data.clone();
    wrong[2 * 9 + 4] = f32::from_bits(wrong[2 * 9 + 4].to_bits() ^ 1); // one ULP
    let raw = dir.join("m.f32");
    write_raw_f32(&raw, &wrong);
    let out = check_exr(&exr, &raw, &image, &[]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("m.exr") && err.contains("MISMATCH"), "{err}");
    assert!(
        err.contains("1 of 45 pixels") && err.contains("x=4, y=2"),
        "{err}"
    );

    write_raw_f32(&raw, &image.data);
    for (attr, needle) in [
        ("fvrDir=0,0.6,0.8", "expected '0,0.6,0.8'"),
        ("fvrDir:v3i=0,0.6,-0.8", "has type v3f"),
        ("fvrNote=cafe", "expected 'cafe'"),
        ("fvrScale=0.2", "fvrScale"),
        ("fvrMissing=1", "missing"),
    ] {
        let out = check_exr(&exr, &raw, &image, &["--attr".into(), attr.into()]);
        assert_eq!(out.status.code(), Some(1), "{attr}: {out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{attr}: {err}");
    }
    let out = check_exr(&exr, &raw, &image, &["--compression".into(), "piz".into()]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
}

#[test]
fn iinfo_lists_the_attributes() {
    let Ok(probe) = Command::new("iinfo").arg("--help").output() else {
        skip("iinfo_lists_the_attributes: iinfo not installed (Debian: openimageio-tools)");
        return;
    };
    let _ = probe;
    let dir = TestDir::new("iinfo");
    let image = smooth_image(61, 37);
    let exr = dir.join("i.exr");
    write_exr(&exr, &image, &attributes(), Compression::Piz).unwrap();
    let out = Command::new("iinfo").arg("-v").arg(&exr).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for needle in [
        "61 x   37, 1 channel, float openexr",
        "channel list: Y",
        "compression: \"piz\"",
        "fvrDir: 0, 0.6, -0.8",
        "fvrMode: \"mip\"",
        "fvrNote: \"café θ=30°\"",
        "fvrSeed: -42",
        "fvrDims: 64, 32, 16",
    ] {
        assert!(text.contains(needle), "iinfo -v lacks {needle:?}:\n{text}");
    }
}

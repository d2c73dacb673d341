//! Cross-check with the independent reader `tools/read_spectrum_store.py`, written from
//! `formats/spectrum.md` alone (pure python + numpy, no code shared with this crate).
//!
//! For stores of several kernels, precisions and encodings the tool must
//! * verify every checksum and decode every brick,
//! * print rows that are bit-identical to what [`SpectrumStore`] and [`Spectrum`] read
//!   (both decode the same bytes: an f32 sample widened, an f16 sample times its power-of-two
//!   scale, exact in binary64 and in binary32),
//! * compute the deapodization of the recorded kernel from the document's definitions of ψ̂
//!   ("Kernels") bit-identical to [`fvr_spectrum::Kernel::deapodization`], and
//! * match the `Density` and `Moment` bands with numpy's FFT of the deapodized volume.
//!
//! Without `python3` + `numpy` the test prints a skip message and passes, unless
//! `FVR_REQUIRE_OPENEXR=1` (set by `tools/test.sh`, which installs numpy), in which case it
//! fails. The zstd case runs only when the `zstandard` module is installed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use fvr_spectrum::{Band, Deapodization, KernelChoice, SpectrumSource};
use fvr_store::{Precision, PrepareOptions, Spectrum, SpectrumStore, Transform};
use fvr_volume::Volume;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/read_spectrum_store.py")
}

/// Prints a skip notice that the test harness does not capture, so that it shows in every
/// `cargo test` log.
fn skip(message: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED {message}");
}

/// Whether `python3` can import `modules`.
fn python_has(modules: &str) -> Result<(), String> {
    match Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
    {
        Ok(out) if out.status.success() => Ok(()),
        Ok(out) => Err(format!(
            "`python3 -c \"import {modules}\"` failed: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
                .trim()
        )),
        Err(e) => Err(format!("cannot run python3: {e}")),
    }
}

/// Whether the reader can run; panics when it cannot but `FVR_REQUIRE_OPENEXR=1` demands it.
fn numpy_available(test: &str) -> bool {
    let Err(reason) = python_has("numpy") else {
        return true;
    };
    if std::env::var("FVR_REQUIRE_OPENEXR").as_deref() == Ok("1") {
        panic!("{test}: FVR_REQUIRE_OPENEXR=1 but {reason} (pip install numpy)");
    }
    skip(&format!(
        "{test}: {reason}; install with `pip install numpy`"
    ));
    false
}

use fvr_testkit::TempDir;

const DIMS: [usize; 3] = [12, 10, 9];
const SPACING: [f64; 3] = [1.0, 1.2, 0.8];

/// A deterministic volume with content up to Nyquist, x fastest.
fn samples() -> Vec<f32> {
    let mut v = Vec::with_capacity(DIMS.iter().product());
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    for k in 0..DIMS[2] {
        for j in 0..DIMS[1] {
            for i in 0..DIMS[0] {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let noise = (s >> 40) as f64 / (1u64 << 24) as f64 - 0.5;
                let (x, y, z) = (i as f64, j as f64, k as f64);
                let smooth = (0.9 * x + 0.4 * y).sin() * (0.6 * z + 0.2 * x).cos()
                    + 0.05 * ((i * 7 + j * 3 + k * 5) % 11) as f64;
                v.push((smooth + 0.2 * noise) as f32);
            }
        }
    }
    v
}

fn write_raw_f32(path: &Path, data: &[f32]) {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

struct Case {
    name: &'static str,
    opts: PrepareOptions,
}

fn cases() -> Vec<Case> {
    let base = |kernel: &str, pad: f64, bands: Vec<Band>| PrepareOptions {
        pad,
        kernel: kernel.parse::<KernelChoice>().unwrap(),
        bands,
        brick: [4, 3],
        memory: 1 << 30,
        transform: Transform::InCore,
        ..Default::default()
    };
    vec![
        Case {
            name: "f32-es7",
            opts: base(
                "es:7",
                2.0,
                vec![
                    Band::Density,
                    Band::Sh { l: 0, m: 0 },
                    Band::Sh { l: 2, m: -1 },
                    Band::Moment { axis: 2 },
                ],
            ),
        },
        Case {
            name: "f16-shuffle-kb6",
            opts: PrepareOptions {
                precision: Precision::F16,
                shuffle: true,
                brick: [3, 5],
                transform: Transform::OutOfCore,
                ..base(
                    "kaiser-bessel:6",
                    1.5,
                    vec![Band::Density, Band::Moment { axis: 0 }],
                )
            },
        },
        Case {
            // pad 1.25: n0 = 15, an odd row (Nyquist column absent).
            name: "f32-shuffle-cubic",
            opts: PrepareOptions {
                shuffle: true,
                ..base("cubic", 1.25, vec![Band::Density])
            },
        },
        Case {
            // The version-1 rule, 1/psi_hat, still written on request.
            name: "f32-es4-continuous",
            opts: PrepareOptions {
                deapodization: Deapodization::Continuous,
                ..base("es:4", 1.5, vec![Band::Density])
            },
        },
        Case {
            name: "f32-linear",
            opts: base("linear", 2.0, vec![Band::Density, Band::Moment { axis: 1 }]),
        },
        Case {
            name: "f16-nearest",
            opts: PrepareOptions {
                precision: Precision::F16,
                ..base("nearest", 1.0, vec![Band::Density])
            },
        },
    ]
}

/// Needs the `zstandard` module on the python side.
fn zstd_case() -> Case {
    Case {
        name: "f16-shuffle-zstd-es5",
        opts: PrepareOptions {
            pad: 1.5,
            kernel: "es:5".parse::<KernelChoice>().unwrap(),
            bands: vec![Band::Density, Band::Sh { l: 1, m: 1 }],
            precision: Precision::F16,
            shuffle: true,
            zstd_level: 3,
            brick: [5, 4],
            memory: 1 << 30,
            transform: Transform::InCore,
            ..Default::default()
        },
    }
}

fn run_reader(args: &[&std::ffi::OsStr]) -> Output {
    Command::new("python3")
        .arg(script())
        .args(args)
        .output()
        .expect("run python3 tools/read_spectrum_store.py")
}

fn text(out: &Output) -> String {
    format!(
        "{}\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// The rows compared: corners, centre, and rows on both sides of brick boundaries.
fn rows_to_compare(n1: usize, n2: usize, brick: [u32; 2]) -> Vec<(usize, usize)> {
    let (by, bz) = (brick[0] as usize, brick[1] as usize);
    let mut rows = vec![
        (0, 0),
        (1, 0),
        (0, 1),
        (n1 / 2, n2 / 2),
        (n1 - 1, n2 - 1),
        (n1 - 1, 0),
        (0, n2 - 1),
        (by.min(n1 - 1), bz.min(n2 - 1)),
        (by - 1, bz - 1),
        (5 % n1, 7 % n2),
    ];
    rows.sort_unstable();
    rows.dedup();
    rows
}

/// `value KY KZ C BAND RE IM` lines → {(ky, kz, c, band): (re, im)}.
fn parse_values(stdout: &str) -> BTreeMap<(usize, usize, usize, usize), (f64, f64)> {
    let mut values = BTreeMap::new();
    for line in stdout.lines() {
        let Some(rest) = line.strip_prefix("value ") else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        assert_eq!(f.len(), 6, "bad line {line:?}");
        let u = |s: &str| s.parse::<usize>().unwrap();
        let x = |s: &str| s.parse::<f64>().unwrap();
        let key = (u(f[0]), u(f[1]), u(f[2]), u(f[3]));
        assert!(
            values.insert(key, (x(f[4]), x(f[5]))).is_none(),
            "{line:?} twice"
        );
    }
    values
}

/// `deapod AXIS I VALUE` lines → per axis, the factors.
fn parse_deapodization(stdout: &str) -> [Vec<f64>; 3] {
    let mut axes: [Vec<f64>; 3] = Default::default();
    for line in stdout.lines() {
        let Some(rest) = line.strip_prefix("deapod ") else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        assert_eq!(f.len(), 3, "bad line {line:?}");
        let d = f[0].parse::<usize>().unwrap();
        assert_eq!(f[1].parse::<usize>().unwrap(), axes[d].len(), "{line:?}");
        axes[d].push(f[2].parse::<f64>().unwrap());
    }
    axes
}

/// Asserts that `values` hold exactly the samples `row(ky, kz)` gives for `rows`.
fn assert_rows_equal<S: SpectrumSource>(
    what: &str,
    src: &S,
    rows: &[(usize, usize)],
    values: &BTreeMap<(usize, usize, usize, usize), (f64, f64)>,
) {
    let meta = src.meta();
    let bands = meta.band_count();
    let mut compared = 0;
    for &(ky, kz) in rows {
        let row = src.row(ky, kz);
        assert_eq!(row.len(), meta.row_len() * bands);
        for c in 0..meta.row_len() {
            for band in 0..bands {
                let ours = row[c * bands + band];
                let (re, im) = *values.get(&(ky, kz, c, band)).unwrap_or_else(|| {
                    panic!("{what}: python printed no ({ky}, {kz}, {c}, {band})")
                });
                assert!(
                    (ours.re as f64).to_bits() == re.to_bits()
                        && (ours.im as f64).to_bits() == im.to_bits(),
                    "{what}: row ({ky}, {kz}) column {c} band {band}: fvr_store {ours}, python {re}{im:+}i"
                );
                compared += 1;
            }
        }
    }
    assert_eq!(
        compared,
        values.len(),
        "{what}: python printed extra values"
    );
}

#[test]
fn python_reader_agrees_with_the_rust_reader() {
    if !numpy_available("python_reader_agrees_with_the_rust_reader") {
        return;
    }
    let dir = TempDir::new("agree");
    let data = samples();
    let raw = dir.join("volume.f32");
    write_raw_f32(&raw, &data);
    let vol = Volume::new(DIMS, SPACING, data).unwrap();

    let mut cases = cases();
    match python_has("zstandard") {
        Ok(()) => cases.push(zstd_case()),
        Err(reason) => skip(&format!(
            "python_reader_agrees_with_the_rust_reader, zstd case: {reason} (pip install zstandard)"
        )),
    }
    for case in cases {
        let path = dir.join(format!("{}.fvrs", case.name));
        fvr_store::prepare(&vol, &case.opts, &path).unwrap();
        let store = SpectrumStore::open(&path).unwrap();
        let meta = store.meta().clone();
        let [_, n1, n2] = meta.padded;
        let rows = rows_to_compare(n1, n2, store.manifest().brick);

        let mut args: Vec<std::ffi::OsString> = vec![
            path.clone().into(),
            "--deapodization".into(),
            "--check-fft".into(),
            raw.clone().into(),
            "--rows".into(),
        ];
        args.extend(rows.iter().map(|(y, z)| format!("{y},{z}").into()));
        let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        let out = run_reader(&args);
        let log = text(&out);
        assert!(out.status.success(), "{}: reader failed: {log}", case.name);
        let stdout = String::from_utf8_lossy(&out.stdout);

        // Every Density, Moment and degree ≤ 1 SH band matched numpy's FFT of the deapodized
        // volume (the reader rebuilds SH bands of degree ≤ 1 only).
        let fft_bands = meta
            .bands
            .iter()
            .filter(|b| !matches!(b, Band::Sh { l, .. } if *l > 1))
            .count();
        assert_eq!(
            stdout.matches("vs numpy FFT").count(),
            fft_bands,
            "{}: {log}",
            case.name
        );

        // The deapodization from the document's ψ̂ equals the code's.
        let deapod = parse_deapodization(&stdout);
        for (d, theirs) in deapod.iter().enumerate() {
            let ours = meta
                .kernel
                .deapodization(meta.dims[d], meta.padded[d], meta.deapodization);
            assert_eq!(theirs.len(), ours.len(), "{}: axis {d}", case.name);
            for (i, (&p, &r)) in theirs.iter().zip(&ours).enumerate() {
                assert!(
                    (p - r).abs() <= 1e-14 * r.abs(),
                    "{}: deapodization axis {d} voxel {i}: python {p:e}, fvr {r:e}",
                    case.name
                );
                // The document gives the evaluation order too (the es quadrature's panels and
                // summation, the products), so with the same libm (python's math and Rust's
                // f64 both call the C library's) the factors agree to the bit; a change of
                // the rule shows as a few ulps.
                assert_eq!(
                    p.to_bits(),
                    r.to_bits(),
                    "{}: deapodization axis {d} voxel {i}: python {p:e}, fvr {r:e} differ in \
                     the last bits: formats/spectrum.md (\"Kernels\") and kernel.rs disagree \
                     on the evaluation order, or the two use different libm",
                    case.name
                );
            }
        }

        // Decoded rows: bit-identical through every Rust read path.
        let values = parse_values(&stdout);
        let expected = rows.len() * meta.row_len() * meta.band_count();
        assert_eq!(values.len(), expected, "{}: {log}", case.name);
        assert_rows_equal(case.name, &store, &rows, &values);
        store.check().unwrap();
        let loaded = store.load().unwrap();
        assert_rows_equal(case.name, &loaded, &rows, &values);
        let spec = Spectrum::open(&path, 1 << 30).unwrap();
        assert!(spec.in_memory());
        assert_rows_equal(case.name, &spec, &rows, &values);
        let mapped = Spectrum::open(&path, 0).unwrap();
        assert!(!mapped.in_memory());
        assert_rows_equal(case.name, &mapped, &rows, &values);
        mapped.check().unwrap();
    }
}

#[test]
fn python_reader_rejects_a_corrupt_brick() {
    if !numpy_available("python_reader_rejects_a_corrupt_brick") {
        return;
    }
    let dir = TempDir::new("corrupt");
    let vol = Volume::new(DIMS, SPACING, samples()).unwrap();
    let path = dir.join("c.fvrs");
    let opts = PrepareOptions {
        brick: [4, 3],
        memory: 1 << 30,
        ..Default::default()
    };
    fvr_store::prepare(&vol, &opts, &path).unwrap();
    let out = run_reader(&[path.as_os_str()]);
    assert!(out.status.success(), "{}", text(&out));

    // One bit of the first brick (which starts right after the 16-byte header).
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[16 + 100] ^= 0x10;
    std::fs::write(&path, &bytes).unwrap();
    let out = run_reader(&[path.as_os_str()]);
    assert!(!out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("brick CRC"), "{}", text(&out));
}

/// Every committed compatibility store (tests/data), read by the independent reader: its
/// checksums, and its bands rebuilt from the closed-form compatibility volume by numpy
/// (Density; SH of degree ≤ 1; the combined store's combinations of those) against the
/// stored samples.
#[test]
fn python_reader_checks_the_committed_stores() {
    if !numpy_available("python_reader_checks_the_committed_stores") {
        return;
    }
    let zstd = python_has("zstandard");
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "fvrs"))
        .collect();
    names.sort();
    assert!(
        names.iter().any(|p| p.ends_with("v2-combined.fvrs"))
            && names.iter().any(|p| p.ends_with("v3-scaled-f32.fvrs"))
            && names.iter().any(|p| p.ends_with("v4-source-f32.fvrs"))
            && names.iter().any(|p| p.ends_with("v5-f32.fvrs")),
        "{names:?}"
    );
    for path in names {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if name.contains("zstd") || name.contains("combined") {
            if let Err(reason) = &zstd {
                skip(&format!("{name}: {reason} (pip install zstandard)"));
                continue;
            }
        }
        // The scaled store's volume is the compatibility volume times 2^60 (compat.rs).
        let pow2 = if name.starts_with("v3-scaled") {
            "60"
        } else {
            "0"
        };
        let out = run_reader(&[
            "--check-compat".as_ref(),
            path.as_os_str(),
            "--volume-pow2".as_ref(),
            pow2.as_ref(),
        ]);
        let t = text(&out);
        assert!(out.status.success(), "{name}: {t}");
        let checked = t.matches("vs numpy FFT").count();
        // Density and Sh(0, 0) of the plain stores (Sh(2, 1) is beyond the reader), both
        // combinations of the combined one.
        assert_eq!(checked, 2, "{name}: bands checked\n{t}");
    }
}

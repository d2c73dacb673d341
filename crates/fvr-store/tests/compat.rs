//! Format compatibility: stores written by an earlier fvr (committed under tests/data) must
//! keep opening and rendering. Each version keeps its files; `regenerate` writes only those of
//! the current version (after a version bump, add the new version's cases and keep the old):
//! `cargo test --release -p fvr-store --test compat -- --ignored regenerate`.

use fvr_core::content_hash;
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_render::{Projector, RenderMode};
use fvr_spectrum::{Band, Deapodization, SpectrumSource};
use fvr_store::{Precision, PrepareOptions, SpectrumStore, Transform, FORMAT_VERSION};
use fvr_volume::Volume;
use std::path::PathBuf;

/// A closed-form volume (independent of the phantom crate, so the files stay meaningful).
fn compat_volume() -> Volume {
    Volume::from_fn([9, 7, 6], [1.0, 1.1, 0.9], |i, j, k| {
        let (x, y, z) = (i as f64, j as f64, k as f64);
        ((0.7 * x + 0.3 * y).sin() * (0.5 * z).cos() + 0.1 * ((i * j + k) % 5) as f64) as f32
    })
    .unwrap()
}

fn bands() -> Vec<Band> {
    vec![
        Band::Density,
        Band::Sh { l: 0, m: 0 },
        Band::Sh { l: 2, m: 1 },
    ]
}

/// (file, format version, options) of the committed stores. Version 1 divided the voxels by
/// ψ̂ (continuous deapodization); version 2 records the rule and writes the discrete one;
/// version 5 keeps the density and the SH bands in two band groups (brick sets).
fn cases() -> Vec<(String, u32, PrepareOptions)> {
    let mut out = Vec::new();
    for (version, deapodization) in [
        (1, Deapodization::Continuous),
        (2, Deapodization::Discrete),
        (5, Deapodization::Discrete),
    ] {
        let base = PrepareOptions {
            pad: 1.25,
            bands: bands(),
            brick: [4, 3],
            memory: 1 << 30,
            transform: Transform::InCore,
            deapodization,
            ..Default::default()
        };
        // Uncompressed, so tools/read_spectrum_store.py can check it without zstd.
        out.push((
            format!("v{version}-f32.fvrs"),
            version,
            PrepareOptions {
                zstd_level: 0,
                ..base.clone()
            },
        ));
        out.push((
            format!("v{version}-f16-shuffle-zstd1.fvrs"),
            version,
            PrepareOptions {
                precision: Precision::F16,
                shuffle: true,
                zstd_level: 1,
                transform: Transform::OutOfCore,
                memory: 40_000,
                ..base
            },
        ));
    }
    out
}

/// A store of `vol` prepared now, in memory.
fn fresh_store(vol: &Volume, opts: &PrepareOptions, name: &str) -> SpectrumStore {
    let prepared = fvr_store::prepare_into(
        &fvr_store::Input::Memory(vol),
        opts,
        content_hash(vol),
        &std::env::temp_dir(),
        Vec::new(),
    )
    .unwrap();
    SpectrumStore::from_bytes(prepared.out, name, 1 << 24).unwrap()
}

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// A store of combined bands (format 2 on: a turntable's few combinations of the SH bands,
/// `formats/spectrum.md`, "Combined bands"), committed as `v2-combined.fvrs`: two combinations
/// of the three SH bands of degree ≤ 1 that are not all zero on this volume.
fn combined_case() -> (&'static str, fvr_core::Combination, PrepareOptions) {
    let r = std::f64::consts::FRAC_1_SQRT_2;
    let combination = fvr_core::Combination {
        sources: vec![
            Band::Sh { l: 0, m: 0 },
            Band::Sh { l: 1, m: -1 },
            Band::Sh { l: 1, m: 1 },
        ],
        rows: vec![vec![r, 0.0, r], vec![0.0, 1.0, 0.0]],
    };
    let opts = PrepareOptions {
        pad: 1.5,
        bands: combination.bands(),
        combination: Some(combination.clone()),
        brick: [4, 3],
        memory: 1 << 30,
        transform: Transform::InCore,
        zstd_level: 3,
        ..Default::default()
    };
    ("v2-combined.fvrs", combination, opts)
}

/// The compatibility volume times 2^`k` (exact in binary).
fn scaled_volume(k: i32) -> Volume {
    let vol = compat_volume();
    let f = 2f64.powi(k);
    let data = vol.data().iter().map(|&v| (v as f64 * f) as f32).collect();
    Volume::new(vol.dims(), vol.spacing(), data).unwrap()
}

/// A store of values scaled down before the transform (format 3 on: the compatibility volume
/// times 2^60, whose SH bands' |∇ρ|² ~ 2^120 summed over the grid are beyond f32), committed as
/// `v3-scaled-f32.fvrs`, uncompressed for tools/read_spectrum_store.py.
fn scaled_case() -> (&'static str, i32, PrepareOptions) {
    let opts = PrepareOptions {
        pad: 1.25,
        bands: bands(),
        brick: [4, 3],
        memory: 1 << 30,
        transform: Transform::InCore,
        zstd_level: 0,
        ..Default::default()
    };
    ("v3-scaled-f32.fvrs", 60, opts)
}

/// How far an image rendered from a committed f32 store may be from one rendered from a
/// store prepared now (relative L2): the two spectra are f32 transforms of the same volume
/// that may round differently — rustfft takes another algorithm without AVX + FMA, and two
/// bands share an FFT along x since format 5's writer — and at pad 1.25 the deapodization
/// (1/ψ̂ of es:7 is 7–14 per axis at this volume's faces, hundreds at its corners) amplifies
/// that rounding in the image. Measured against the committed v3/v4 stores: 8.4e-7 with AVX2
/// (the pairing), 1.16e-6 on an SSE4.1-only CPU and 1.19e-6 on x86-64's baseline (qemu-x86_64
/// `-cpu Westmere`, `-cpu qemu64`). The nearest miss it must tell, a store deapodized by the
/// other rule, is 1.1e-4 off (asserted in `committed_stores_still_open_and_render`).
const F32_TOL: f64 = 1e-5;

/// The source a version-4 compatibility store records (format 4 on: provenance).
const V4_SOURCE: &str = "/data/compat/volume.nrrd";

/// A store with provenance, committed as `v4-source-f32.fvrs` (uncompressed, for
/// tools/read_spectrum_store.py).
fn v4_case() -> (&'static str, PrepareOptions) {
    let opts = PrepareOptions {
        pad: 1.25,
        bands: bands(),
        brick: [4, 3],
        memory: 1 << 30,
        transform: Transform::InCore,
        zstd_level: 0,
        source: Some(V4_SOURCE.into()),
        ..Default::default()
    };
    ("v4-source-f32.fvrs", opts)
}

/// The committed version-4 store names its source and creation time, serves the request it
/// was made for, and renders as a store prepared now without provenance (version 2); a store
/// prepared now with a source is version 4 and stamped with the present time.
#[test]
fn committed_v4_store_records_its_source() {
    let vol = compat_volume();
    let (name, opts) = v4_case();
    let store = SpectrumStore::open(&data(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    store.verify().unwrap();
    let m = store.manifest();
    assert_eq!(m.format_version, 4, "{name}");
    assert_eq!(m.source, V4_SOURCE);
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs();
    // Made on or after 2026-12-17 (when version 4 began), and not in the future.
    assert!(
        (1_797_465_600..=now).contains(&m.created_unix),
        "{}",
        m.created_unix
    );
    assert_eq!(m.value_exponent, 0);
    assert!(fvr_store::CacheRequest::new(&vol, &opts).served_by(m));
    let plain = PrepareOptions {
        source: None,
        ..opts.clone()
    };
    let unit = fresh_store(&vol, &plain, "plain");
    assert_eq!(
        unit.manifest().format_version,
        5,
        "no provenance, but the density and SH bands in two groups: version 5"
    );
    assert!(unit.manifest().source.is_empty() && unit.manifest().created_unix == 0);
    let basis = ViewBasis::new([0.3, -0.5, 0.8], None).unwrap();
    let grid = ImageGrid::default_for(vol.extent(), vol.spacing(), None).unwrap();
    let a = Projector::new()
        .render(&store, &[1.0, 0.0, 0.0], &basis, &grid)
        .unwrap()
        .data;
    let b = Projector::new()
        .render(&unit, &[1.0, 0.0, 0.0], &basis, &grid)
        .unwrap()
        .data;
    assert!(b.iter().any(|v| *v != 0.0));
    let err = fvr_testkit::rel_l2(&a, &b);
    assert!(err < F32_TOL, "{name}: {err:e}");
    let fresh = fresh_store(&vol, &opts, "fresh");
    let f = fresh.manifest();
    assert_eq!((f.format_version, f.source.as_str()), (5, V4_SOURCE));
    assert!(f.created_unix + 60 >= now && f.created_unix <= now + 60);
    // One kind of band: no groups, so version 4 with provenance and 2 without.
    let density = |source: Option<String>| {
        fresh_store(
            &vol,
            &PrepareOptions {
                bands: vec![Band::Density],
                source,
                ..opts.clone()
            },
            "density",
        )
        .manifest()
        .clone()
    };
    let (d4, d2) = (density(Some(V4_SOURCE.into())), density(None));
    assert_eq!((d4.format_version, d2.format_version), (4, 2));
    assert!(d4.groups.is_empty() && d2.groups.is_empty());
    assert_eq!(f.groups, vec![1, 2]);
    // A manifest round-trips through its bytes in every version it can be written in.
    for m in [d2, d4, unit.manifest().clone(), f.clone()] {
        let back = fvr_store::Manifest::decode(&m.encode(), "m").unwrap();
        assert_eq!(back, m, "version {}", m.format_version);
    }
}

#[test]
#[ignore = "writes the committed compatibility stores"]
fn regenerate() {
    let vol = compat_volume();
    for (name, version, opts) in cases() {
        if version == FORMAT_VERSION {
            fvr_store::prepare(&vol, &opts, &data(&name)).unwrap();
        }
    }
    if FORMAT_VERSION == 2 {
        let (name, _, opts) = combined_case();
        fvr_store::prepare(&vol, &opts, &data(name)).unwrap();
    }
    if FORMAT_VERSION == 3 {
        let (name, k, opts) = scaled_case();
        fvr_store::prepare(&scaled_volume(k), &opts, &data(name)).unwrap();
    }
    if FORMAT_VERSION == 4 {
        let (name, opts) = v4_case();
        fvr_store::prepare(&vol, &opts, &data(name)).unwrap();
    }
}

/// The committed scaled store records its exponent (the one prepared now), is version 3, and
/// renders, in X-ray and in an SH band, 2^k and 2^2k times the images of the unscaled volume.
#[test]
fn committed_scaled_store_still_opens_and_renders() {
    let (name, k, opts) = scaled_case();
    let vol = scaled_volume(k);
    let store = SpectrumStore::open(&data(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    store.verify().unwrap();
    let m = store.manifest();
    assert_eq!(m.format_version, 3, "{name}");
    let now = fvr_store::value_scale(&fvr_store::Input::Memory(&vol), &opts).unwrap();
    assert!(now.exponent() > 0);
    assert_eq!(
        m.value_exponent,
        now.exponent(),
        "{name}: the exponent rule changed"
    );
    assert_eq!(store.meta().value_scale, now);
    assert_eq!(
        m.content_hash,
        content_hash(&vol),
        "{name}: hash scheme changed"
    );
    assert!(fvr_store::CacheRequest::new(&vol, &opts).served_by(m));
    let unit = fresh_store(&compat_volume(), &opts, "unit");
    assert_eq!(
        unit.manifest().format_version,
        5,
        "unscaled stores are not version 3 (5: the density and SH bands are grouped)"
    );
    assert_eq!(unit.manifest().value_exponent, 0);
    let basis = ViewBasis::new([0.3, -0.5, 0.8], None).unwrap();
    let grid = ImageGrid::default_for(vol.extent(), vol.spacing(), None).unwrap();
    // Density alone (degree 1), then Sh(0, 0) and Sh(2, 1) (degree 2).
    for (weights, degree) in [([1.0f32, 0.0, 0.0], 1), ([0.0, 1.0, -0.7], 2)] {
        let a = Projector::new()
            .render(&store, &weights, &basis, &grid)
            .unwrap()
            .data;
        let f = 2f64.powi(degree * k);
        let b: Vec<f32> = Projector::new()
            .render(&unit, &weights, &basis, &grid)
            .unwrap()
            .data
            .iter()
            .map(|&v| (v as f64 * f) as f32)
            .collect();
        assert!(b.iter().all(|v| v.is_finite()) && b.iter().any(|v| *v != 0.0));
        let err = fvr_testkit::rel_l2(&a, &b);
        assert!(err < F32_TOL, "{name} degree {degree}: {err:e}");
    }
    // Weights across degrees have no one factor: refused, not rendered wrong.
    let mixed = Projector::new().render(&store, &[1.0, 1.0, 0.0], &basis, &grid);
    assert!(matches!(
        mixed,
        Err(fvr_render::RenderError::MixedDegrees { .. })
    ));
}

/// The committed combined store keeps its combination, is served only to the same one, and
/// renders as the general store of its sources with the weights it stands for.
#[test]
fn committed_combined_store_still_opens_and_renders() {
    let vol = compat_volume();
    let (name, combination, opts) = combined_case();
    let store = SpectrumStore::open(&data(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    store.verify().unwrap();
    let m = store.manifest();
    assert_eq!(m.format_version, 2);
    assert_eq!(m.combination.as_ref(), Some(&combination), "{name}");
    assert_eq!(store.meta().bands, combination.bands());
    assert!(fvr_store::CacheRequest::new(&vol, &opts).served_by(m));
    let mut other = combination.clone();
    other.rows[1] = vec![0.0, 0.0, 1.0];
    let other = PrepareOptions {
        combination: Some(other),
        ..opts.clone()
    };
    assert!(
        !fvr_store::CacheRequest::new(&vol, &other).served_by(m),
        "another combination is not served by this store"
    );
    let general = fresh_store(
        &vol,
        &PrepareOptions {
            bands: combination.sources.clone(),
            combination: None,
            zstd_level: 0,
            ..opts.clone()
        },
        "general",
    );
    let basis = ViewBasis::new([0.3, -0.5, 0.8], None).unwrap();
    let grid = ImageGrid::default_for(vol.extent(), vol.spacing(), None).unwrap();
    // Weights u on the combined bands stand for w = Cᵀu on the sources.
    let u = [0.8f32, -1.1];
    let w: Vec<f32> = (0..combination.sources.len())
        .map(|k| {
            (0..2)
                .map(|j| combination.rows[j][k] * u[j] as f64)
                .sum::<f64>() as f32
        })
        .collect();
    let a = Projector::new()
        .render(&store, &u, &basis, &grid)
        .unwrap()
        .data;
    let b = Projector::new()
        .render(&general, &w, &basis, &grid)
        .unwrap()
        .data;
    assert!(
        b.iter().any(|v| *v != 0.0),
        "the reference image is not empty"
    );
    let err = fvr_testkit::rel_l2(&a, &b);
    assert!(err < F32_TOL, "{name}: image differs by {err:e}");
}

#[test]
fn committed_stores_still_open_and_render() {
    let vol = compat_volume();
    let basis = ViewBasis::new([0.3, -0.5, 0.8], None).unwrap();
    let grid = ImageGrid::default_for(vol.extent(), vol.spacing(), None).unwrap();
    let mode = RenderMode::Xray;
    for (name, version, opts) in cases() {
        let store = SpectrumStore::open(&data(&name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        store.verify().unwrap();
        let m = store.manifest();
        assert_eq!(m.format_version, version, "{name}");
        assert_eq!(store.meta().deapodization, opts.deapodization, "{name}");
        // The cache serves a request only from a store deapodized the same way.
        assert!(
            fvr_store::CacheRequest::new(&vol, &opts).served_by(m),
            "{name}"
        );
        let other = match opts.deapodization {
            Deapodization::Continuous => Deapodization::Discrete,
            Deapodization::Discrete => Deapodization::Continuous,
        };
        let flipped = PrepareOptions {
            deapodization: other,
            ..opts.clone()
        };
        assert!(
            !fvr_store::CacheRequest::new(&vol, &flipped).served_by(m),
            "{name}"
        );
        assert_eq!(
            m.content_hash,
            content_hash(&vol),
            "{name}: hash scheme changed"
        );
        assert_eq!(m.precision, opts.precision);
        assert_eq!(m.shuffle, opts.shuffle);
        assert_eq!(m.codec, opts.codec());
        assert_eq!(m.gradient.as_deref(), Some("central"));
        assert_eq!(
            store.meta().bands,
            bands(),
            "{name}: bands in canonical order"
        );
        // Renders like a spectrum computed now (f32 to rounding, f16 to its precision).
        let fresh = fresh_store(
            &vol,
            &PrepareOptions {
                precision: Precision::F32,
                zstd_level: 0,
                transform: Transform::InCore,
                ..opts.clone()
            },
            "fresh",
        );
        let weights = mode.weights(&basis, &store.meta().bands).unwrap();
        let a = Projector::new()
            .render(&store, &weights, &basis, &grid)
            .unwrap()
            .data;
        let b = Projector::new()
            .render(&fresh, &weights, &basis, &grid)
            .unwrap()
            .data;
        store.check().unwrap();
        let err = fvr_testkit::rel_l2(&a, &b);
        // f16 keeps ~2^-12 relative per value, which the same deapodization amplifies to
        // ~5e-3 in the image.
        let tol = match opts.precision {
            Precision::F32 => F32_TOL,
            Precision::F16 => 1e-2,
        };
        assert!(err < tol, "{name}: image differs by {err:e}");
        // The bound tells a misread store: the other deapodization is far outside it.
        if opts.precision == Precision::F32 {
            let wrong = fresh_store(
                &vol,
                &PrepareOptions {
                    zstd_level: 0,
                    transform: Transform::InCore,
                    ..flipped.clone()
                },
                "flipped",
            );
            let c = Projector::new()
                .render(&wrong, &weights, &basis, &grid)
                .unwrap()
                .data;
            let off = fvr_testkit::rel_l2(&a, &c);
            eprintln!("{name}: {err:e} from a fresh store, {off:e} from the other deapodization");
            assert!(off > 10.0 * F32_TOL, "{name}: {off:e}");
        }
    }
}

/// The committed version-5 stores keep the density and the SH bands in two band groups
/// (brick sets): a reader of one group decodes only that group's bricks — a damaged brick of
/// the other group goes unnoticed by it and is reported by a reader of that group — and its
/// samples are those of the whole store's bands, bit for bit.
#[test]
fn committed_v5_store_reads_one_band_group() {
    for name in ["v5-f32.fvrs", "v5-f16-shuffle-zstd1.fvrs"] {
        let path = data(name);
        let whole = SpectrumStore::open(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(whole.manifest().groups, vec![1, 2], "{name}");
        assert_eq!(whole.brick_count(), 2 * whole.grid().count(), "{name}");
        assert_eq!(whole.selected_groups(), &[0, 1]);
        // Bricks and tiles past the store's are errors naming the file, not panics.
        let (bricks, tiles) = (whole.brick_count(), whole.grid().count());
        let past = [
            whole.decode(bricks).err(),
            whole.decode_tile(tiles).err(),
            whole.tile(tiles).err(),
        ];
        for e in past {
            let e = e.expect("an error").to_string();
            assert!(
                e.contains(name) && e.contains("requested of a store"),
                "{e}"
            );
        }
        assert!(whole.decode(bricks - 1).is_ok() && whole.tile(tiles - 1).is_ok());
        let all = whole.meta().band_count();
        let [_, n1, n2] = whole.meta().padded;
        // Damage the SH bricks of tile 1 in a copy of the file.
        let mut bytes = std::fs::read(&path).unwrap();
        let sh_brick = whole.groups().brick(1, 1);
        let at = whole.brick_bytes(sh_brick).unwrap();
        bytes[(at.start + at.end) as usize / 2] ^= 0x40;
        let dir = fvr_testkit::TempDir::new("v5-damaged");
        let damaged = dir.path().join(name);
        std::fs::write(&damaged, &bytes).unwrap();
        for (want, group, range) in [
            (vec![Band::Density], 0, 0..1),
            (
                vec![Band::Sh { l: 2, m: 1 }, Band::Sh { l: 0, m: 0 }],
                1,
                1..3,
            ),
        ] {
            let part = SpectrumStore::open_selecting(&path, 1 << 24, Some(&want)).unwrap();
            assert_eq!(part.selected_groups(), &[group], "{name}");
            assert_eq!(part.meta().bands, bands()[range.clone()].to_vec());
            let n = range.len();
            for kz in 0..n2 {
                for ky in 0..n1 {
                    let (p, w) = (part.row(ky, kz), whole.row(ky, kz));
                    assert_eq!(p.len() * all, w.len() * n);
                    for (c, col) in p.chunks_exact(n).enumerate() {
                        for (b, v) in col.iter().enumerate() {
                            let u = w[c * all + range.start + b];
                            assert!(
                                v.re.to_bits() == u.re.to_bits()
                                    && v.im.to_bits() == u.im.to_bits(),
                                "{name}: row ({ky}, {kz}) column {c} band {b}"
                            );
                        }
                    }
                }
            }
            let tiles = part.grid().count() as u64;
            assert_eq!(part.cache_stats().decodes, tiles, "{name}");
            let values = (n1 * n2 * part.meta().row_len() * n) as u64;
            assert_eq!(part.cache_stats().decoded_bytes, values * 8, "{name}");
            part.check().unwrap();
            // The damaged copy: only the reader of the SH group meets the damage.
            let hurt = SpectrumStore::open_selecting(&damaged, 1 << 24, Some(&want)).unwrap();
            let result = hurt.load().map(|_| ());
            match group {
                0 => result.unwrap_or_else(|e| panic!("{name}: the density group read {e}")),
                _ => {
                    let e = result
                        .expect_err("the damaged SH brick is found")
                        .to_string();
                    assert!(e.contains(&format!("brick {sh_brick}")), "{name}: {e}");
                }
            }
        }
        // Loaded whole, a selection holds only its bands.
        let spec = fvr_store::Spectrum::open_for(
            &path,
            1 << 30,
            fvr_store::Load::Auto,
            Some(&[Band::Density]),
        )
        .unwrap();
        assert!(spec.in_memory());
        assert_eq!(spec.meta().bands, vec![Band::Density]);
        assert_eq!(
            spec.manifest().bands,
            bands(),
            "the manifest is the store's"
        );
    }
}

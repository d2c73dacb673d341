//! The store: encodings, rendering through the brick cache, and everything that must fail
//! loudly (corrupt bricks, truncation, newer versions, bad magic).

mod common;

use common::*;
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_render::{Projector, RenderMode};
use fvr_spectrum::{Band, SpectrumSource};
use fvr_store::{
    Codec, Precision, PrepareOptions, Spectrum, SpectrumStore, StoreError, Transform, FOOTER_LEN,
    FORMAT_VERSION,
};
use fvr_volume::Volume;

fn views() -> Vec<ViewBasis> {
    (0..8)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 8.0;
            ViewBasis::new([a.cos(), 0.35, a.sin()], None).unwrap()
        })
        .collect()
}

fn grid(vol: &Volume) -> ImageGrid {
    ImageGrid::default_for(vol.extent(), vol.spacing(), None).unwrap()
}

fn render<S: SpectrumSource>(
    s: &S,
    mode: &RenderMode,
    basis: &ViewBasis,
    g: &ImageGrid,
) -> Vec<f32> {
    let w = mode.weights(basis, &s.meta().bands).unwrap();
    // The portable sums: a store read through its brick cache (row by row) and a spectrum in
    // memory then add every tap in the same order, so equal values give equal pixels (the
    // SIMD sums of in-memory spectra agree within 1e-6, fvr-render's tests).
    Projector::new()
        .with_isa(fvr_render::Isa::Portable)
        .expect("the portable build runs everywhere")
        .render(s, &w, basis, g)
        .unwrap()
        .data
}

fn opts(bands: Vec<Band>) -> PrepareOptions {
    PrepareOptions {
        bands,
        brick: [4, 4],
        memory: 1 << 30,
        ..Default::default()
    }
}

#[test]
fn every_encoding_round_trips() {
    let tmp = TempDir::new("enc");
    let vol = volume([17, 14, 12], [1.0, 1.0, 1.3], 3);
    let bands = [vec![Band::Density], sh_bands(2)].concat();
    let reference = in_core(&vol, &opts(bands.clone()));
    for precision in [Precision::F32, Precision::F16] {
        for shuffle in [false, true] {
            for zstd_level in [0, 1, 9] {
                let o = PrepareOptions {
                    precision,
                    shuffle,
                    zstd_level,
                    ..opts(bands.clone())
                };
                let store = open_bytes(store_bytes(&vol, &o, tmp.path()), 1 << 26);
                let m = store.manifest();
                assert_eq!((m.precision, m.shuffle), (precision, shuffle));
                assert_eq!(m.codec == Codec::None, zstd_level == 0);
                let err = max_rel_diff(&store, &reference);
                match precision {
                    Precision::F32 => assert_eq!(err, 0.0),
                    Precision::F16 => assert!(err < 1e-3, "f16 error {err:e}"),
                }
                // The whole-store fast path holds the same values.
                let loaded = store.load().unwrap();
                assert_eq!(max_rel_diff(&loaded, &store), 0.0);
                store.verify().unwrap();
            }
        }
    }
}

/// A store renders exactly like the in-memory spectrum, also when its cache holds only a few
/// bricks; and a turntable with a cache big enough decodes each brick at most once.
#[test]
fn renders_through_the_cache_and_decodes_each_brick_once() {
    let tmp = TempDir::new("render");
    let vol = volume([24, 20, 22], [1.0; 3], 5);
    let o = opts(vec![Band::Density]);
    let bytes = store_bytes(&vol, &o, tmp.path());
    let reference = in_core(&vol, &o);
    let g = grid(&vol);
    let mode = RenderMode::Xray;

    let store = open_bytes(bytes.clone(), 1 << 28);
    let bricks = store.grid().count() as u64;
    for basis in views() {
        let a = render(&store, &mode, &basis, &g);
        let b = render(&reference, &mode, &basis, &g);
        assert_eq!(a, b);
    }
    store.check().unwrap();
    let first = store.cache_stats();
    assert!(first.decodes <= bricks, "{first:?}, {bricks} bricks");
    assert_eq!(first.evictions, 0);
    // A second turn decodes nothing.
    for basis in views() {
        render(&store, &mode, &basis, &g);
    }
    assert_eq!(store.cache_stats().decodes, first.decodes);

    // A cache of a few bricks (the floor of four of the largest) still renders correctly.
    let small = open_bytes(bytes, 0);
    for basis in views().iter().take(3) {
        assert_eq!(
            render(&small, &mode, basis, &g),
            render(&reference, &mode, basis, &g)
        );
    }
    let s = small.cache_stats();
    assert!(s.evictions > 0 && s.decodes > bricks, "{s:?}");
    assert!(s.resident_bytes <= s.budget_bytes, "{s:?}");
}

/// f16 storage: the error it adds to rendered images stays at the 1e-4 level.
#[test]
fn f16_adds_little_error_to_images() {
    let tmp = TempDir::new("f16");
    let vol = volume([20, 20, 20], [1.0; 3], 9);
    let mode = RenderMode::Contour {
        k: 8,
        lmax: 2,
        window: fvr_sh::ShWindow::None,
    };
    let o = opts(mode.bands());
    let f32s = open_bytes(store_bytes(&vol, &o, tmp.path()), 1 << 28);
    let f16o = PrepareOptions {
        precision: Precision::F16,
        shuffle: true,
        ..o
    };
    let f16s = open_bytes(store_bytes(&vol, &f16o, tmp.path()), 1 << 28);
    let g = grid(&vol);
    for basis in views().iter().take(3) {
        let e = rel_l2(
            &render(&f16s, &mode, basis, &g),
            &render(&f32s, &mode, basis, &g),
        );
        assert!(e < 5e-4, "f16 image error {e:e}");
    }
}

/// Offset of brick `b` read from the store bytes (footer → index).
fn brick_offset(bytes: &[u8], b: usize) -> usize {
    let f = &bytes[bytes.len() - FOOTER_LEN..];
    let index = u64::from_le_bytes(f[0..8].try_into().unwrap()) as usize;
    let e = &bytes[index + 24 * b..];
    u64::from_le_bytes(e[0..8].try_into().unwrap()) as usize
}

#[test]
fn a_corrupt_brick_is_an_error_naming_file_and_brick() {
    let tmp = TempDir::new("corrupt");
    let vol = volume([16, 15, 14], [1.0; 3], 2);
    let o = opts(vec![Band::Density]);
    let mut bytes = store_bytes(&vol, &o, tmp.path());
    // Brick 0 holds the DC row, which every view reads.
    let at = brick_offset(&bytes, 0) + 5;
    bytes[at] ^= 0x10;
    let store = open_bytes(bytes.clone(), 1 << 26);
    let g = grid(&vol);
    // The render itself returns the store's error, not an image.
    let w = RenderMode::Xray
        .weights(&views()[0], &store.meta().bands)
        .unwrap();
    let r = Projector::new().render(&store, &w, &views()[0], &g);
    let Err(fvr_render::RenderError::Source(e)) = r else {
        panic!("a corrupt brick gave an image")
    };
    assert!(e.to_string().contains("brick 0"), "{e}");
    let err = store.check().unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(err, StoreError::CorruptBrick { brick: 0, .. }),
        "{msg}"
    );
    assert!(msg.contains("test-store") && msg.contains("brick 0") && msg.contains("checksum"));
    // Sticky: still an error on the next check, and from verify and load.
    assert!(store.check().is_err());
    assert!(store.verify().is_err());
    assert!(store.load().unwrap_err().to_string().contains("brick 0"));

    // The same through a memory-mapped file names the path.
    let path = tmp.path().join("bad.fvrs");
    std::fs::write(&path, &bytes).unwrap();
    let spec = Spectrum::open(&path, 1).unwrap(); // budget 1 byte: mapped, not loaded
    assert!(!spec.in_memory());
    let w = RenderMode::Xray
        .weights(&views()[1], &spec.meta().bands)
        .unwrap();
    assert!(Projector::new().render(&spec, &w, &views()[1], &g).is_err());
    let msg = spec.check().unwrap_err().to_string();
    assert!(
        msg.contains(&path.display().to_string()) && msg.contains("brick 0"),
        "{msg}"
    );
    // Loading it whole fails the same way.
    let msg = Spectrum::open(&path, u64::MAX).err().unwrap().to_string();
    assert!(msg.contains("brick 0"), "{msg}");
}

#[test]
fn truncated_newer_and_foreign_files_are_refused_clearly() {
    let tmp = TempDir::new("refuse");
    let vol = volume([10, 9, 8], [1.0; 3], 4);
    let bytes = store_bytes(&vol, &opts(vec![Band::Density]), tmp.path());
    let open = |b: Vec<u8>| SpectrumStore::from_bytes(b, "x.fvrs", 1 << 20).map(|_| ());

    // Truncation anywhere: the footer is gone.
    for cut in [bytes.len() - 1, bytes.len() / 2, 20, 9] {
        let err = open(bytes[..cut].to_vec()).unwrap_err();
        assert!(
            matches!(err, StoreError::Truncated { .. }),
            "cut {cut}: {err}"
        );
        assert!(err.to_string().contains("x.fvrs"), "{err}");
    }
    // A newer format version, in the footer or the header.
    let mut newer = bytes.clone();
    let n = newer.len();
    let next = FORMAT_VERSION as u8 + 1;
    newer[n - FOOTER_LEN + 40] = next;
    let err = open(newer).unwrap_err();
    assert!(
        matches!(
            err,
            StoreError::NewerVersion { found, supported, .. }
                if found == next as u32 && supported == FORMAT_VERSION
        ),
        "{err}"
    );
    assert!(err.to_string().contains("newer"), "{err}");
    let mut newer = bytes.clone();
    newer[8] = 7;
    assert!(matches!(
        open(newer).unwrap_err(),
        StoreError::NewerVersion { found: 7, .. }
    ));
    // Not a store at all.
    let mut foreign = bytes.clone();
    foreign[0] = b'X';
    let err = open(foreign).unwrap_err();
    assert!(matches!(err, StoreError::BadMagic { .. }), "{err}");
    assert!(
        err.to_string().contains("not an fvr spectrum store"),
        "{err}"
    );
    let err = open(b"NRRD0004\n".to_vec()).unwrap_err();
    assert!(matches!(err, StoreError::BadMagic { .. }), "{err}");
    // A flipped manifest byte is caught by its checksum.
    let mut bad = bytes.clone();
    let f = &bytes[n - FOOTER_LEN..];
    let manifest_at = u64::from_le_bytes(f[16..24].try_into().unwrap()) as usize;
    bad[manifest_at + 3] ^= 1;
    assert!(open(bad)
        .unwrap_err()
        .to_string()
        .contains("manifest checksum"));

    // On disk: an empty and a truncated file.
    let p = tmp.path().join("t.fvrs");
    std::fs::write(&p, &bytes[..bytes.len() - 30]).unwrap();
    let err = SpectrumStore::open(&p).unwrap_err();
    assert!(matches!(err, StoreError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains(&p.display().to_string()));
    std::fs::write(&p, b"").unwrap();
    assert!(SpectrumStore::open(&p).is_err());
    assert!(fvr_store::read_manifest(&p).is_err());
}

/// The out-of-core and in-core paths produce stores that render identically, and the cache
/// renders an SH store larger than its budget.
#[test]
fn out_of_core_store_renders_like_in_core() {
    let tmp = TempDir::new("oocr");
    let vol = volume([18, 16, 15], [1.0; 3], 11);
    let mode = RenderMode::Contour {
        k: 8,
        lmax: 2,
        window: fvr_sh::ShWindow::None,
    };
    let o = opts(mode.bands());
    let a = open_bytes(store_bytes(&vol, &o, tmp.path()), 1 << 28);
    let ooc = PrepareOptions {
        memory: 300_000,
        transform: Transform::OutOfCore,
        ..o
    };
    let b = open_bytes(store_bytes(&vol, &ooc, tmp.path()), 0);
    assert!(b.decoded_bytes() > b.cache_stats().budget_bytes as u64);
    let g = grid(&vol);
    for basis in views().iter().take(2) {
        assert_eq!(render(&a, &mode, basis, &g), render(&b, &mode, basis, &g));
    }
}

/// A batch of views renders in one pass over the store: with a cache of only a few bricks,
/// view-by-view rendering decodes bricks many times over, the batch decodes each at most once,
/// and both give the same images (the order of the additions differs, so to rounding).
#[test]
fn a_batch_of_views_decodes_each_brick_once() {
    let tmp = TempDir::new("batch");
    let vol = volume([22, 19, 24], [1.0, 1.1, 0.9], 8);
    let g = grid(&vol);
    for (mode, interp) in [
        (RenderMode::Xray, fvr_spectrum::DEFAULT_KERNEL),
        (RenderMode::Xray, fvr_spectrum::KernelChoice::Linear),
        (
            RenderMode::Contour {
                k: 8,
                lmax: 4,
                window: fvr_sh::ShWindow::None,
            },
            fvr_spectrum::KernelChoice::Cubic,
        ),
    ] {
        let o = PrepareOptions {
            kernel: interp,
            ..opts(mode.bands())
        };
        let bytes = store_bytes(&vol, &o, tmp.path());
        let requests: Vec<(Vec<f32>, ViewBasis)> = views()
            .into_iter()
            .map(|b| (mode.weights(&b, &o.bands).unwrap(), b))
            .collect();

        let one_by_one = open_bytes(bytes.clone(), 0);
        let bricks = one_by_one.grid().count() as u64;
        let want: Vec<Vec<f32>> = requests
            .iter()
            .map(|(w, b)| Projector::new().render(&one_by_one, w, b, &g).unwrap().data)
            .collect();
        let per_view = one_by_one.cache_stats().decodes;

        let batched = open_bytes(bytes, 0);
        let got = Projector::new()
            .render_batch(&batched, &requests, &g)
            .unwrap();
        batched.check().unwrap();
        let decodes = batched.cache_stats().decodes;
        println!(
            "{interp} {mode:?}: {bricks} bricks, view by view {per_view} decodes, batch {decodes}"
        );
        assert!(decodes <= bricks, "{decodes} decodes of {bricks} bricks");
        assert!(
            per_view > 2 * bricks,
            "{per_view}: the cache is not small enough to show it"
        );
        assert_eq!(got.len(), want.len());
        for (a, b) in got.iter().zip(&want) {
            assert_eq!((a.width, a.height), (g.width, g.height));
            let peak = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let worst = a
                .data
                .iter()
                .zip(b)
                .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
            assert!(worst <= 2e-6 * peak, "{interp}: {worst} vs peak {peak}");
        }
    }
}

/// A store of combined bands: each band is its row's combination of the SH sources, so a view
/// rendered with the projected weights equals the general store's; the manifest records the
/// combination, and inconsistent requests are refused.
#[test]
fn combined_bands_are_combinations_of_their_sources() {
    let tmp = TempDir::new("combined");
    let vol = volume([15, 13, 12], [1.0, 1.2, 0.9], 5);
    let sources = sh_bands(2);
    let s = sources.len();
    let r = std::f64::consts::FRAC_1_SQRT_2;
    let mut rows = vec![vec![0.0; s], vec![0.0; s]];
    (rows[0][0], rows[0][s - 1]) = (r, r);
    rows[1][2] = 1.0;
    let combination = fvr_core::Combination {
        sources: sources.clone(),
        rows,
    };
    let combined = PrepareOptions {
        bands: combination.bands(),
        combination: Some(combination.clone()),
        ..opts(vec![])
    };
    let store =
        SpectrumStore::from_bytes(store_bytes(&vol, &combined, tmp.path()), "c.fvrs", 1 << 24)
            .unwrap();
    assert_eq!(store.manifest().combination.as_ref(), Some(&combination));
    assert_eq!(store.meta().bands, combination.bands());
    // A manifest whose combination disagrees with its bands is refused on reading.
    let m = store.manifest();
    let mut short = combination.clone();
    short.rows[1].pop();
    let mut one = combination.clone();
    one.rows.pop();
    for (what, c) in [
        ("short row", Some(short)),
        ("rank", Some(one)),
        ("none", None),
    ] {
        let bad = fvr_store::Manifest {
            combination: c,
            ..m.clone()
        };
        let err = bad.meta("c.fvrs").expect_err(what).to_string();
        assert!(
            err.contains("c.fvrs") && err.contains("combin"),
            "{what}: {err}"
        );
    }
    let general = in_core(&vol, &opts(sources.clone()));
    let g = grid(&vol);
    let basis = &views()[3];
    // Weights on the combined bands u, and the sources' weights w = Cᵀu they stand for.
    let u = [0.7f32, -1.3];
    let w: Vec<f32> = (0..s)
        .map(|k| {
            (0..2)
                .map(|j| combination.rows[j][k] * u[j] as f64)
                .sum::<f64>() as f32
        })
        .collect();
    let a = Projector::new().render(&store, &u, basis, &g).unwrap().data;
    let b = Projector::new()
        .render(&general, &w, basis, &g)
        .unwrap()
        .data;
    let err = fvr_testkit::rel_l2(&a, &b);
    assert!(err < 1e-5, "{err:e}");
    // Bands other than the combination's, or combined bands without one, are refused.
    for bad in [
        PrepareOptions {
            bands: sources.clone(),
            ..combined.clone()
        },
        PrepareOptions {
            combination: None,
            ..combined.clone()
        },
        PrepareOptions {
            combination: Some(fvr_core::Combination {
                sources: vec![Band::Density],
                rows: vec![vec![1.0]],
            }),
            bands: vec![Band::Combined { index: 0 }],
            ..combined.clone()
        },
    ] {
        let err = fvr_store::prepare_into(
            &fvr_store::Input::Memory(&vol),
            &bad,
            fvr_core::content_hash(&vol),
            tmp.path(),
            Vec::new(),
        )
        .err()
        .expect("refused");
        assert!(matches!(err, StoreError::Invalid(_)), "{err}");
    }
}

/// `write_spectrum` encodes the next chunk of bricks while it writes this one: the bytes are
/// still those of the store written in order, and a writer that fails part-way is an error
/// (the encoding thread stops), not a hang or a short file reported as written.
#[test]
fn the_pipelined_brick_writer_writes_in_order_and_stops_on_a_failing_writer() {
    let tmp = fvr_testkit::TempDir::new("pipelined-writer");
    let vol = volume([20, 18, 16], [1.0, 0.9, 1.2], 5);
    let opts = PrepareOptions {
        bands: sh_bands(2),
        brick: [2, 2],
        ..Default::default()
    };
    let bytes = store_bytes(&vol, &opts, tmp.path());
    let store = open_bytes(bytes.clone(), 1 << 20);
    let spec = store.load().unwrap();
    let manifest = store.manifest().clone();
    let mut w = fvr_store::StoreWriter::new(Vec::new(), manifest.clone()).unwrap();
    fvr_store::write_spectrum(&mut w, &spec).unwrap();
    assert_eq!(w.finish().unwrap(), bytes, "the rewritten store differs");

    /// Accepts `left` bytes, then fails every write.
    struct Failing {
        left: usize,
    }
    impl std::io::Write for Failing {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            if self.left == 0 {
                return Err(std::io::Error::other("disk full"));
            }
            let n = b.len().min(self.left);
            self.left -= n;
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let mut w = fvr_store::StoreWriter::new(
        Failing {
            left: bytes.len() / 3,
        },
        manifest,
    )
    .unwrap();
    let err = fvr_store::write_spectrum(&mut w, &spec).unwrap_err();
    assert!(err.to_string().contains("disk full"), "{err}");
}

/// A store file prepared in core whose bricks are its values as they stand (f32, not
/// shuffled, uncompressed, one band group) is transformed straight into its mapped brick
/// section; its bytes are those of the same store built in memory brick by brick, for grids
/// the bricks do not divide, one band and several. The other encodings and band groups take
/// the written way, and say so.
#[test]
fn mapped_bricks_are_the_bytes_of_written_ones() {
    let tmp = TempDir::new("mapped");
    let vol = volume([17, 14, 12], [1.0, 0.8, 1.3], 9);
    let with = |bands: Vec<Band>, pad: f64, brick: [usize; 2]| PrepareOptions {
        bands,
        pad,
        brick,
        transform: Transform::InCore,
        ..Default::default()
    };
    let cases = [
        (with(vec![Band::Density], 2.0, [4, 4]), true),
        (with(sh_bands(2), 1.5, [3, 5]), true),
        (with(vec![Band::Density], 1.25, [64, 1]), true),
        (
            with([vec![Band::Density], sh_bands(1)].concat(), 2.0, [4, 4]),
            false,
        ),
        (
            PrepareOptions {
                precision: Precision::F16,
                ..with(vec![Band::Density], 2.0, [4, 4])
            },
            false,
        ),
        (
            PrepareOptions {
                zstd_level: 1,
                ..with(vec![Band::Density], 2.0, [4, 4])
            },
            false,
        ),
        (
            PrepareOptions {
                shuffle: true,
                ..with(vec![Band::Density], 2.0, [4, 4])
            },
            false,
        ),
    ];
    for (i, (o, mapped)) in cases.iter().enumerate() {
        let path = tmp.path().join(format!("s{i}.fvrs"));
        let report = fvr_store::prepare(&vol, o, &path).unwrap();
        assert_eq!(report.transform, Transform::InCore);
        assert_eq!(
            report.bricks_mapped,
            *mapped && fvr_core::atomic::APPEND_MAPPED,
            "case {i}"
        );
        let file = std::fs::read(&path).unwrap();
        assert!(
            file == store_bytes(&vol, o, tmp.path()),
            "case {i}: the file differs from the store built in memory"
        );
        assert_eq!(report.file_bytes, file.len() as u64);
        SpectrumStore::open(&path).unwrap().verify().unwrap();
    }
}

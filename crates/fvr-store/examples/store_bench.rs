//! Store measurements for BENCHMARKS.md: size, speed and added image error of every
//! encoding, and the cost of brick shapes for rendering through the cache.
//!
//! `cargo run --release -p fvr-store --example store_bench -- encodings VOLUME [MODE]`
//! `cargo run --release -p fvr-store --example store_bench -- bricks VOLUME`
//!
//! MODE is `xray` (default) or `contour` (k = 8, L = 4, central gradient). VOLUME is any
//! format fvr reads.

use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_render::{Projector, RenderMode};
use fvr_spectrum::{HalfSpectrum, SpectrumSource};
use fvr_store::{
    write_spectrum, Input, Precision, PrepareOptions, Spectrum, SpectrumStore, StoreWriter,
    Transform,
};
use fvr_testkit::rel_l2;
use std::time::Instant;

fn views() -> Vec<ViewBasis> {
    [[0.0, 0.0, -1.0], [0.3, -0.5, 0.81], [-0.7, 0.2, 0.4]]
        .iter()
        .map(|&d| ViewBasis::new(d, None).unwrap())
        .collect()
}

fn render<S: SpectrumSource>(
    p: &Projector,
    s: &S,
    mode: &RenderMode,
    basis: &ViewBasis,
    grid: &ImageGrid,
) -> Vec<f32> {
    let w = mode.weights(basis, &s.meta().bands).unwrap();
    p.render(s, &w, basis, grid).unwrap().data
}

fn best<T>(n: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut out = None;
    let mut t = f64::INFINITY;
    for _ in 0..n {
        let s = Instant::now();
        let v = f();
        t = t.min(s.elapsed().as_secs_f64());
        out = Some(v);
    }
    (t, out.unwrap())
}

fn store_bytes(spec: &HalfSpectrum, opts: &PrepareOptions, vol: &fvr_volume::Volume) -> Vec<u8> {
    let m = fvr_store::manifest_for(
        &Input::Memory(vol),
        opts,
        fvr_core::content_hash(vol),
        opts.brick,
        Transform::InCore,
    )
    .unwrap();
    let mut w = StoreWriter::new(Vec::new(), m).unwrap();
    write_spectrum(&mut w, spec).unwrap();
    w.finish().unwrap()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let what = args.first().map(String::as_str).unwrap_or("encodings");
    let path = std::path::PathBuf::from(args.get(1).expect("VOLUME"));
    let vol = fvr_volume::open_lps(&path).unwrap();
    let mode = match args.get(2).map(String::as_str) {
        Some("contour") => RenderMode::Contour {
            k: 8,
            lmax: 4,
            window: fvr_sh::ShWindow::None,
        },
        _ => RenderMode::Xray,
    };
    let base = PrepareOptions {
        bands: mode.bands(),
        memory: 1 << 34,
        transform: Transform::InCore,
        zstd_level: 0,
        ..Default::default()
    };
    let clock = Instant::now();
    let (_, built) = best(1, || {
        fvr_store::prepare_into(
            &Input::Memory(&vol),
            &base,
            fvr_core::content_hash(&vol),
            &std::env::temp_dir(),
            Vec::new(),
        )
        .unwrap()
    });
    let reference = SpectrumStore::from_bytes(built.out, "f32", 1 << 34)
        .unwrap()
        .load()
        .unwrap();
    let m = reference.meta();
    let grid = ImageGrid::default_for(vol.extent(), vol.spacing(), None).unwrap();
    println!(
        "# {} {:?} spacing {:?}, padded {:?}, {} band(s), mode {}, image {}x{}; transform {:.2} s",
        path.display(),
        vol.dims(),
        vol.spacing(),
        m.padded,
        m.band_count(),
        mode.name(),
        grid.width,
        grid.height,
        clock.elapsed().as_secs_f64()
    );
    let p = Projector::new();
    let ref_images: Vec<Vec<f32>> = views()
        .iter()
        .map(|v| render(&p, &reference, &mode, v, &grid))
        .collect();
    let raw = (m.row_len() * m.band_count() * m.padded[1] * m.padded[2] * 8) as f64;

    match what {
        "encodings" => {
            println!(
                "| precision | shuffle | zstd | size / f32 half spectrum | encode MB/s | decode MB/s | image error (max over 3 views) |"
            );
            println!("|---|---|---|---|---|---|---|");
            for precision in [Precision::F32, Precision::F16] {
                for shuffle in [false, true] {
                    for level in [0, 1, 3, 9] {
                        if level == 0 && shuffle {
                            continue;
                        }
                        let o = PrepareOptions {
                            precision,
                            shuffle,
                            zstd_level: level,
                            ..base.clone()
                        };
                        let (te, bytes) = best(2, || store_bytes(&reference, &o, &vol));
                        let size = bytes.len() as f64;
                        let store = SpectrumStore::from_bytes(bytes, "s", 1 << 34).unwrap();
                        let (td, loaded) = best(2, || store.load().unwrap());
                        let err = ref_images
                            .iter()
                            .zip(views())
                            .map(|(r, v)| rel_l2(&render(&p, &loaded, &mode, &v, &grid), r))
                            .fold(0.0, f64::max);
                        println!(
                            "| {precision} | {} | {} | {:.3} | {:.0} | {:.0} | {err:.1e} |",
                            if shuffle { "yes" } else { "no" },
                            if level == 0 {
                                "off".to_string()
                            } else {
                                level.to_string()
                            },
                            size / raw,
                            raw / te / 1e6,
                            raw / td / 1e6,
                        );
                    }
                }
            }
        }
        "bricks" => {
            let (t_axis, _) = best(3, || render(&p, &reference, &mode, &views()[0], &grid));
            let (t_obl, _) = best(3, || render(&p, &reference, &mode, &views()[1], &grid));
            println!(
                "in-memory spectrum: {:.0} ms per axis view, {:.0} ms per oblique view (best of 3)",
                t_axis * 1e3,
                t_obl * 1e3
            );
            println!(
                "| brick (ky×kz) | bricks | size / f32 | first axis view: ms, decoded MiB | warm axis view ms | first oblique view: ms, decoded MiB | warm oblique view ms |"
            );
            println!("|---|---|---|---|---|---|---|");
            for brick in [[2, 2], [4, 4], [8, 8], [16, 16], [32, 32], [8, 32]] {
                let o = PrepareOptions {
                    brick,
                    ..base.clone()
                };
                let bytes = store_bytes(&reference, &o, &vol);
                let size = bytes.len() as f64;
                let mut cells = Vec::new();
                let mut count = 0;
                for (vi, view) in [(0usize, "axis"), (1, "oblique")] {
                    let store = SpectrumStore::from_bytes(bytes.clone(), "s", 1 << 34).unwrap();
                    count = store.grid().count();
                    let s = Instant::now();
                    let img = render(&p, &store, &mode, &views()[vi], &grid);
                    let t = s.elapsed().as_secs_f64();
                    assert_eq!(img, ref_images[vi], "{view}");
                    let st = store.cache_stats();
                    cells.push(format!(
                        "{:.0}, {:.0}",
                        t * 1e3,
                        st.resident_bytes as f64 / (1 << 20) as f64
                    ));
                    let (tw, _) = best(3, || render(&p, &store, &mode, &views()[vi], &grid));
                    cells.push(format!("{:.0}", tw * 1e3));
                }
                println!(
                    "| {}×{} | {count} | {:.3} | {} | {} | {} | {} |",
                    brick[0],
                    brick[1],
                    size / raw,
                    cells[0],
                    cells[1],
                    cells[2],
                    cells[3]
                );
            }
            // The whole-store fast path.
            let o = base.clone();
            let file =
                std::env::temp_dir().join(format!("store-bench-{}.fvrs", std::process::id()));
            std::fs::write(&file, store_bytes(&reference, &o, &vol)).unwrap();
            let s = Instant::now();
            let spec = Spectrum::open(&file, u64::MAX).unwrap();
            let t_load = s.elapsed().as_secs_f64();
            assert!(spec.in_memory());
            let (t, _) = best(3, || render(&p, &spec, &mode, &views()[1], &grid));
            println!(
                "Spectrum::open (whole store into memory): {:.0} ms; then {:.0} ms per oblique view",
                t_load * 1e3,
                t * 1e3
            );
            let _ = std::fs::remove_file(&file);
        }
        other => panic!("unknown measurement {other:?}: encodings or bricks"),
    }
}

//! Time to first image through the store cache, as `fvr render` would do it (see the crate
//! docs): open the input, find a store serving the request in `$FVR_CACHE` (or build one),
//! open it (whole into memory when it fits `--memory`, else mapped), render one view.
//!
//! `cargo run --release -p fvr-store --example first_image -- VOLUME [xray|contour] [MEMORY]`
//!
//! Run it with an empty `FVR_CACHE` for the cold number, again for the warm one.

use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_render::{Projector, RenderMode};
use fvr_spectrum::SpectrumSource;
use fvr_store::{CacheRequest, Input, PrepareOptions, Spectrum};
use fvr_volume::fvol::FvolReader;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = std::path::PathBuf::from(&args[0]);
    let mode = match args.get(1).map(String::as_str) {
        Some("contour") => RenderMode::Contour {
            k: 8,
            lmax: 4,
            window: fvr_sh::ShWindow::None,
        },
        _ => RenderMode::Xray,
    };
    let memory = args
        .get(2)
        .map(|s| fvr_store::parse_size(s).unwrap())
        .unwrap_or_else(fvr_store::default_memory);
    let start = Instant::now();
    let mut lap = {
        let mut last = Instant::now();
        move |what: &str| {
            eprintln!("{what}: {:.3} s", last.elapsed().as_secs_f64());
            last = Instant::now();
        }
    };
    let volume;
    let reader = fvr_volume::fvol::is_fvol(&path).then(|| FvolReader::open(&path).unwrap());
    let input = if let Some(reader) = &reader {
        Input::Fvol(reader)
    } else {
        volume = fvr_volume::open_lps(&path).unwrap();
        Input::Memory(&volume)
    };
    lap("open input (fvol: header only; else read)");
    let opts = PrepareOptions {
        bands: mode.bands(),
        memory,
        ..Default::default()
    };
    let req = CacheRequest::for_input(&input, &opts);
    lap("content hash");
    let dir = fvr_store::cache_dir();
    let path = match fvr_store::find_in_dir(&dir, &req) {
        Some(p) => {
            lap("cache lookup: hit");
            p
        }
        None => {
            lap("cache lookup: miss");
            let c = fvr_store::prepare_cached_in(&dir, &input, &opts).unwrap();
            let r = c.built.as_ref().unwrap();
            eprintln!(
                "  ({}: transform {:.2} s, bricks {:.2} s, fsync {:.2} s)",
                r.transform, r.transform_seconds, r.encode_seconds, r.sync_seconds
            );
            lap("prepare");
            c.path
        }
    };
    let spec = Spectrum::open(&path, memory).unwrap();
    lap(if spec.in_memory() {
        "open store (loaded into memory)"
    } else {
        "open store (mapped)"
    });
    let m = spec.meta();
    let extent = fvr_store::extent(m);
    let grid = ImageGrid::default_for(extent, m.spacing, None).unwrap();
    let basis = ViewBasis::new([0.3, -0.5, 0.81], None).unwrap();
    let w = mode.weights(&basis, &m.bands).unwrap();
    let img = Projector::new().render(&spec, &w, &basis, &grid).unwrap();
    spec.check().unwrap();
    lap(&format!("render {}x{}", img.width, img.height));
    println!(
        "first image: {:.3} s ({})",
        start.elapsed().as_secs_f64(),
        path.display()
    );
}

//! `fvr bench`: how fast views render from a prepared spectrum (a benchmark, not a test).

use crate::common::{load_volume, view_attributes, ViewArgs};
use crate::render::ModeArgs;
use anyhow::{bail, Result};
use fvr_exr::{AttrValue, Compression, Image};
use fvr_phantom::{GaussianMixture, PhantomKind};
use fvr_render::{Projector, RenderMode};
use fvr_spectrum::{KernelChoice, SpectrumSource, DEFAULT_KERNEL};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Input volume; or use --phantom.
    #[arg(required_unless_present = "phantom")]
    pub input: Option<PathBuf>,
    /// A built-in phantom instead of an input file (gaussians also reports the error against
    /// its closed-form projection in X-ray mode).
    #[arg(long, conflicts_with = "input")]
    pub phantom: Option<PhantomKind>,
    /// Phantom edge length in voxels.
    #[arg(long, default_value_t = 128)]
    pub phantom_size: usize,
    /// Phantom seed (gaussians).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub mode: ModeArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    #[arg(long, default_value_t = 2.0)]
    pub pad: f64,
    #[arg(long, default_value_t = DEFAULT_KERNEL)]
    pub interp: KernelChoice,
    /// Number of turntable views timed (after one warm-up view): about +z at 20° elevation.
    #[arg(long, default_value_t = 16, conflicts_with = "views_file")]
    pub views: usize,
    /// Time the views of this file instead of a turntable, one `dx,dy,dz[,ux,uy,uz]` per line
    /// (as `fvr render --views`), e.g. the gantry angles of another projector.
    #[arg(long)]
    pub views_file: Option<PathBuf>,
    /// EXR compression used to time writing.
    #[arg(long, default_value = "zip")]
    pub exr_compression: Compression,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: BenchArgs) -> Result<()> {
    crate::common::check_pad(a.pad)?;
    if a.views == 0 || a.views > 100_000 {
        bail!("--views must be in 1..=100000");
    }
    let first = a.view.basis()?;
    let mode = a.mode.mode(&first, true)?;
    let (vol, mixture) = match (&a.input, a.phantom) {
        (Some(p), _) => (load_volume(p)?, None),
        (None, Some(kind)) => {
            let dims = [a.phantom_size; 3];
            if !(1..=1024).contains(&a.phantom_size) {
                bail!("--phantom-size must be in 1..=1024");
            }
            let vol = fvr_phantom::build(kind, dims, [1.0; 3], a.seed)?;
            let mix = (kind == PhantomKind::Gaussians)
                .then(|| GaussianMixture::seeded(dims, [1.0; 3], a.seed));
            (vol, mix)
        }
        (None, None) => bail!("give an input file or --phantom"),
    };
    let t = Instant::now();
    let spec = crate::render::build_spectrum(&vol, &mode, &a.mode.gradient, a.pad, a.interp)?;
    let prepare_s = t.elapsed().as_secs_f64();
    let grid = a.view.grid(&vol)?;
    let views = match &a.views_file {
        Some(path) => crate::render::read_views_file(path)?,
        None => fvr_geometry::turntable(a.views, [0.0, 0.0, 1.0], 20.0)?,
    };
    let projector = Projector::new();
    let tmp = std::env::temp_dir().join(format!("fvr-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let (mut slice, mut ifft, mut write, mut err_sum) = (0.0, 0.0, 0.0, 0.0);
    // One warm-up view: plans, page faults, caches.
    let w0 = mode
        .weights(&views[0], &spec.meta().bands)
        .expect("built for the mode");
    let _ = projector.render(&spec, &w0, &views[0], &grid);
    for (i, basis) in views.iter().enumerate() {
        let weights = mode
            .weights(basis, &spec.meta().bands)
            .expect("built for the mode");
        let img = projector.render(&spec, &weights, basis, &grid);
        slice += img.slice_seconds;
        ifft += img.ifft_seconds;
        if let (Some(mix), RenderMode::Xray) = (&mixture, &mode) {
            let want = mix.project(basis, &grid);
            let num: f64 = img
                .data
                .iter()
                .zip(&want)
                .map(|(x, y)| (*x as f64 - y).powi(2))
                .sum();
            let den: f64 = want.iter().map(|y| y * y).sum();
            err_sum += (num / den).sqrt();
        }
        let mut attrs = view_attributes(basis, &grid);
        attrs.push(("fvrMode".into(), AttrValue::Text(mode.name().into())));
        let t = Instant::now();
        let image = Image {
            width: img.width,
            height: img.height,
            data: img.data,
        };
        fvr_exr::write_exr(
            &tmp.join(format!("b.{i:04}.exr")),
            &image,
            &attrs,
            a.exr_compression,
        )?;
        write += t.elapsed().as_secs_f64();
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let n = views.len() as f64;
    let ms_per_view = (slice + ifft) * 1e3 / n;
    let p = spec.meta().padded;
    let rel_l2 = (mixture.is_some() && mode == RenderMode::Xray).then(|| err_sum / n);
    if a.json {
        let out = serde_json::json!({
            "input": a.input.as_ref().map(|p| p.display().to_string()),
            "phantom": a.phantom.map(|k| k.to_string()),
            "dims": vol.dims(),
            "mode": mode.name(),
            "bands": spec.meta().band_count(),
            "interp": a.interp.to_string(),
            "pad": a.pad,
            "padded": p,
            "image": [grid.width, grid.height],
            "views": views.len(),
            "views_file": a.views_file.as_ref().map(|p| p.display().to_string()),
            "threads": rayon::current_num_threads(),
            "prepare_s": prepare_s,
            "slice_ms": slice * 1e3 / n,
            "ifft_ms": ifft * 1e3 / n,
            "ms_per_view": ms_per_view,
            "write_ms": write * 1e3 / n,
            "exr_compression": a.exr_compression.to_string(),
            "fps": 1000.0 / ms_per_view,
            "rel_l2": rel_l2,
        });
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!(
            "{} {}x{}x{} {} bands {} pad {} → image {}x{}: prepare {:.2} s; per view: slice {:.2} ms, inverse FFT {:.2} ms, total {:.2} ms ({:.1} fps); write {:.2} ms ({}){}",
            mode.name(),
            vol.dims()[0],
            vol.dims()[1],
            vol.dims()[2],
            spec.meta().band_count(),
            a.interp,
            a.pad,
            grid.width,
            grid.height,
            prepare_s,
            slice * 1e3 / n,
            ifft * 1e3 / n,
            ms_per_view,
            1000.0 / ms_per_view,
            write * 1e3 / n,
            a.exr_compression,
            rel_l2.map(|e| format!("; rel L2 vs closed form {e:.2e}")).unwrap_or_default()
        );
    }
    Ok(())
}

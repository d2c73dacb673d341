//! `fvr bench`: how fast views render from a prepared spectrum (a benchmark, not a test).

use crate::common::AccuracyArgs;
use crate::common::{load_volume, ModeArgs, ViewArgs, INPUT_FORMATS};
use anyhow::{bail, Result};
use fvr::{Cache, Compression, RenderMode, Spectra, SpectraOptions};
use fvr_phantom::{GaussianMixture, PhantomKind};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
#[command(after_help = format!("Inputs: {INPUT_FORMATS}."))]
pub struct BenchArgs {
    /// Input volume (see below for the formats); or use --phantom.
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
    pub read: crate::common::ReadArgs,
    #[command(flatten)]
    pub mode: ModeArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub accuracy: AccuracyArgs,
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
    /// Render the views back to back, writing none (as the Python binding and the viewer
    /// use them, and as other projectors are timed): by default each view is written to an
    /// EXR after it is rendered, as `fvr render` does, and the write timed apart, which leaves
    /// the next view's caches cold. JSON `write_ms` and `exr_compression` are then null.
    #[arg(long, conflicts_with = "exr_compression")]
    pub no_write: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: BenchArgs) -> Result<()> {
    let choice = a.accuracy.resolve(a.json)?;
    if a.views == 0 || a.views > 100_000 {
        bail!("--views must be in 1..=100000");
    }
    let resolved = a.mode.resolve(true)?;
    let mode = resolved.for_view(&a.view.basis()?);
    let (vol, mixture) = match (&a.input, a.phantom) {
        (Some(p), _) => (load_volume(p, &a.read, false)?, None),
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
    let dims = vol.dims();
    let opts = SpectraOptions {
        pad: choice.pad,
        kernel: choice.kernel,
        gradient: a.mode.gradient,
        cache: Cache::Off,
        combination: None,
        ..Default::default()
    };
    let spec = Spectra::obtain(&fvr::Input::from_volume(vol), &resolved.bands(), &opts)?;
    let prepare_s = t.elapsed().as_secs_f64();
    let grid = spec.grid(a.view.size, a.view.pixel)?;
    let views = match &a.views_file {
        Some(path) => crate::render::read_views_file(path)?,
        None => fvr_geometry::turntable(a.views, [0.0, 0.0, 1.0], 20.0)?,
    };
    let tmp = std::env::temp_dir().join(format!("fvr-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let (mut slice, mut ifft, mut write, mut err_sum) = (0.0, 0.0, 0.0, 0.0);
    let mut slab = [0.0f64; 2];
    let mut slab_points = 0usize;
    // Nominal work of the views (fvr::view_flops): the slicer's direct sum and the FFT.
    let (mut slice_flops, mut ifft_flops) = (0.0, 0.0);
    let width = spec.meta().kernel.width();
    let bands = spec.meta().band_count();
    // The mixture's closed form is the band-limited model's limit, not the linear model's.
    let closed_form_applies = resolved.request.voxel_model == fvr::VoxelModel::BandLimited;
    // One warm-up view: plans, page faults, caches.
    fvr::render_views(&spec, &resolved, &views[..1], &grid, 0, false, |_| Ok(true))?;
    fvr::render_views(&spec, &resolved, &views, &grid, 0, true, |f| {
        slice += f.slice_seconds;
        ifft += f.ifft_seconds;
        slab[0] += f.slab_seconds[0];
        slab[1] += f.slab_seconds[1];
        slab_points += f.slab_points;
        if let fvr::Method::Fourier {
            period: [mx, my], ..
        } = f.attributes.method
        {
            let (s, i) = fvr::view_flops((mx / 2 + 1) * my, width, bands, mx, my);
            slice_flops += s;
            ifft_flops += i;
        }
        if let (Some(mix), RenderMode::Xray, true) = (&mixture, &mode, closed_form_applies) {
            let want = mix.project(&f.attributes.basis, &grid);
            err_sum += rel_l2(&f.image.data, &want);
        }
        if a.no_write {
            return Ok(true);
        }
        let t = Instant::now();
        f.write(
            &fvr::frame_path(&tmp.join("b.exr"), f.index),
            None,
            &mut fvr::SequencePreview::default(),
            a.exr_compression,
        )?;
        write += t.elapsed().as_secs_f64();
        Ok(true)
    })?;
    let _ = std::fs::remove_dir_all(&tmp);
    // This machine's limits, measured after the views so they do not warm anything for them.
    let peak = fvr::measure_peak(3);
    let timing = Timing {
        slice_flops,
        ifft_flops,
        peak,
        views: views.len(),
        slice,
        slab,
        slab_bytes: slab_points as f64 * (bands + 1) as f64 * 8.0,
        ifft,
        write,
        prepare_s,
        rel_err: (mixture.is_some() && mode == RenderMode::Xray && closed_form_applies)
            .then(|| err_sum / views.len() as f64),
    };
    report(&a, &choice, &timing, dims, &mode, spec.meta(), &grid)
}

/// The measured seconds of a bench run.
struct Timing {
    views: usize,
    /// Nominal flops of all views (fvr::view_flops).
    slice_flops: f64,
    ifft_flops: f64,
    peak: fvr::MachinePeak,
    slice: f64,
    /// Of `slice`: planning and combining the slab (fvr_render::Rendered::slab_seconds).
    slab: [f64; 2],
    /// Bytes the slab combine moved over all views: per combined grid point, one complex f32
    /// read per band and one written.
    slab_bytes: f64,
    ifft: f64,
    write: f64,
    prepare_s: f64,
    /// Mean relative L2 against the closed form (Gaussian phantom, X-ray).
    rel_err: Option<f64>,
}

/// Prints a bench run as one JSON object or one line.
fn report(
    a: &BenchArgs,
    choice: &fvr::AccuracyChoice,
    t: &Timing,
    dims: [usize; 3],
    mode: &RenderMode,
    meta: &fvr_spectrum::SpectrumMeta,
    grid: &fvr::ImageGrid,
) -> Result<()> {
    let (slice, ifft, write, prepare_s, rel_err) =
        (t.slice, t.ifft, t.write, t.prepare_s, t.rel_err);
    let n = t.views as f64;
    let ms_per_view = (slice + ifft) * 1e3 / n;
    let p = meta.padded;
    let total = slice + ifft + write;
    let share = |x: f64| if total > 0.0 { x / total } else { 0.0 };
    let slice_gflops = t.slice_flops / slice.max(1e-12) / 1e9;
    let ifft_gflops = t.ifft_flops / ifft.max(1e-12) / 1e9;
    // The combine's achieved memory rate (what it reads and writes, against the copy loop's
    // read + write rate): the slab's one memory-bound pass.
    let combine_gbs = (t.slab[1] > 0.0).then(|| t.slab_bytes / t.slab[1] / 1e9);
    if a.json {
        let out = serde_json::json!({
            "input": a.input.as_ref().map(|p| p.display().to_string()),
            "phantom": a.phantom.map(|k| k.to_string()),
            "dims": dims,
            "mode": mode.name(),
            "voxel_model": a.mode.voxel_model.name(),
            "bands": meta.band_count(),
            "interp": choice.kernel.to_string(),
            "pad": choice.pad,
            "predicted_error": choice.predicted_error,
            "quality": a.accuracy.quality.map(|q| q.to_string()),
            "max_error": a.accuracy.max_error,
            "padded": p,
            "image": [grid.width, grid.height],
            "views": t.views,
            "views_file": a.views_file.as_ref().map(|p| p.display().to_string()),
            "threads": rayon::current_num_threads(),
            "prepare_s": prepare_s,
            "slice_ms": slice * 1e3 / n,
            "ifft_ms": ifft * 1e3 / n,
            "ms_per_view": ms_per_view,
            "write_ms": (!a.no_write).then(|| write * 1e3 / n),
            "exr_compression": (!a.no_write).then(|| a.exr_compression.to_string()),
            "fps": 1000.0 / ms_per_view,
            "rel_l2": rel_err,
            "share": {"slice": share(slice), "ifft": share(ifft), "write": share(write)},
            "slab_plan_ms": t.slab[0] * 1e3 / n,
            "slab_combine_ms": t.slab[1] * 1e3 / n,
            "slab_combine_gbs": combine_gbs,
            "sample_ms": (slice - t.slab[0] - t.slab[1]) * 1e3 / n,
            "slice_gflops_nominal": slice_gflops,
            "ifft_gflops_nominal": ifft_gflops,
            "peak_gflops": t.peak.gflops,
            "peak_copy_gbs": t.peak.copy_gbs,
            "peak_isa": t.peak.isa,
            "slicer_isa": fvr_render::Isa::selected().name(),
            "sampler_isa": fvr_render::Isa::selected().sampler().name(),
        });
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!(
            "{} {}x{}x{} {} bands {} pad {} → image {}x{}: prepare {:.2} s; per view: slice {:.2} ms, inverse FFT {:.2} ms, total {:.2} ms ({:.1} fps); {}{}",
            mode.name(),
            dims[0],
            dims[1],
            dims[2],
            meta.band_count(),
            choice.kernel,
            choice.pad,
            grid.width,
            grid.height,
            prepare_s,
            slice * 1e3 / n,
            ifft * 1e3 / n,
            ms_per_view,
            1000.0 / ms_per_view,
            if a.no_write {
                "views back to back, not written".to_string()
            } else {
                format!("write {:.2} ms ({})", write * 1e3 / n, a.exr_compression)
            },
            rel_err.map(|e| format!("; rel L2 vs closed form {e:.2e}")).unwrap_or_default()
        );
        println!(
            "  share of view time: slice {:.0} %{} [{}], inverse FFT {:.0} %, write {:.0} %; nominal rates: slice {:.1} GFLOP/s (direct sum of {} taps × {} bands), inverse FFT {:.1} GFLOP/s; this machine: {:.0} GFLOP/s f32 FMA ({}, {} threads), {:.1} GB/s copy (read + write)",
            100.0 * share(slice),
            if t.slab[0] + t.slab[1] > 0.0 {
                format!(
                    " (slab plan {:.0} %, slab combine {:.0} % at {:.1} GB/s, sampling {:.0} %)",
                    100.0 * share(t.slab[0]),
                    100.0 * share(t.slab[1]),
                    combine_gbs.unwrap_or(0.0),
                    100.0 * share(slice - t.slab[0] - t.slab[1])
                )
            } else {
                String::new()
            },
            isa_label(fvr_render::Isa::selected()),
            100.0 * share(ifft),
            100.0 * share(write),
            slice_gflops,
            meta.kernel.width().pow(3),
            meta.band_count(),
            ifft_gflops,
            t.peak.gflops,
            t.peak.isa,
            t.peak.threads,
            t.peak.copy_gbs,
        );
    }
    Ok(())
}

/// The slicer's instruction set as the bench prints it: one name, or the sampling tiles' and
/// the combine's where they differ ([`fvr_render::Isa::sampler`]).
fn isa_label(isa: fvr_render::Isa) -> String {
    match isa.sampler() {
        s if s == isa => isa.name().to_string(),
        s => format!("sampling {s}, combine {isa}"),
    }
}

/// Relative L2 distance of an image from a reference.
fn rel_l2(got: &[f32], want: &[f64]) -> f64 {
    let num: f64 = got
        .iter()
        .zip(want)
        .map(|(x, y)| (*x as f64 - y).powi(2))
        .sum();
    let den: f64 = want.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

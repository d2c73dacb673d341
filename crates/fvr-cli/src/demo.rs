//! `fvr demo`: the built-in default job, no input file needed.

use crate::common::Stopwatch;
use anyhow::{Context, Result};
use fvr::{Cache, Compression, ModeKind, ModeRequest, Spectra, SpectraOptions};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct DemoArgs {
    /// Where to write the images (created if missing).
    #[arg(long, default_value = "fvr-demo")]
    pub out: PathBuf,
    /// Edge length of the phantom in voxels.
    #[arg(long, default_value_t = 128)]
    pub size: usize,
    /// Number of turntable views.
    #[arg(long, default_value_t = 8)]
    pub views: usize,
}

pub fn run(a: DemoArgs) -> Result<()> {
    if a.size < 2 || a.size > 1024 {
        anyhow::bail!("--size must be in 2..=1024, got {}", a.size);
    }
    if a.views == 0 || a.views > 10_000 {
        anyhow::bail!("--views must be in 1..=10000, got {}", a.views);
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create the output directory", a.out.display()))?;
    let mut clock = Stopwatch::new(false);
    let n = a.size;
    let input = fvr::Input::from_volume(fvr_phantom::shepp_logan([n; 3], [1.0; 3])?);
    clock.lap(&format!("built the Shepp–Logan phantom ({n}³)"));
    // X-ray, and the contours `fvr render --mode contour` would give at k = 8 (its default
    // tolerance). The phantom's edges are one voxel sharp: central differences would turn
    // them into a comb of spectral aliases, so the contours use the smoothed gradient.
    let gradient = fvr::GradientOperator::Gaussian { sigma: 1.5 };
    let modes = [ModeKind::Xray, ModeKind::Contour].map(|kind| ModeRequest {
        kind,
        gradient,
        ..Default::default()
    });
    let opts = SpectraOptions {
        gradient: Some(gradient),
        cache: Cache::Off,
        combination: None,
        ..Default::default()
    };
    let mut jobs = Vec::new();
    for m in &modes {
        let mode = m.resolve()?;
        let spectra = Spectra::obtain(&input, &mode.bands(), &opts)?;
        jobs.push((mode, spectra));
    }
    let p = jobs[0].1.meta().padded;
    clock.lap(&format!(
        "forward FFTs {}x{}x{} ({}, pad {}): {} density band and {} contour bands (k = {}, L = {})",
        p[0],
        p[1],
        p[2],
        opts.kernel,
        opts.pad,
        jobs[0].1.meta().band_count(),
        jobs[1].1.meta().band_count(),
        modes[1].k,
        jobs[1].0.degree.map(|d| d.lmax).unwrap_or(0)
    ));
    let grid = jobs[0].1.grid(None, None)?;
    // A turntable about the head's long axis (z), head up.
    let views = fvr::turntable(a.views, [0.0, 0.0, 1.0], 0.0)?;
    let mut render_ms = Vec::new();
    let mut written: Vec<Vec<String>> = vec![Vec::new(); a.views];
    let mut write_s = 0.0;
    for (mode, spectra) in &jobs {
        let name = mode.request.kind.name();
        // One preview window per turntable (its first frame's), so the previews do not flicker.
        let mut preview = fvr::SequencePreview::default();
        let stats = fvr::render_views(spectra, mode, &views, &grid, 0, true, |f| {
            let t = std::time::Instant::now();
            let exr = fvr::frame_path(&a.out.join(format!("shepp-logan-{name}.exr")), f.index);
            let png = fvr::frame_path(&a.out.join(format!("shepp-logan-{name}.png")), f.index);
            f.write(&exr, Some(&png), &mut preview, Compression::Zip)?;
            write_s += t.elapsed().as_secs_f64();
            written[f.index].push(format!("{}  {}", exr.display(), png.display()));
            Ok(true)
        })?;
        render_ms.push((stats.slice_seconds + stats.ifft_seconds) * 1e3 / a.views as f64);
    }
    for line in written {
        println!("{}", line.join("  "));
    }
    eprintln!(
        "fvr: rendered {} views of {}x{}: {:.1} ms per X-ray view, {:.1} ms per contour view (slice + inverse FFT); {:.1} ms per view writing EXR + PNG",
        a.views, grid.width, grid.height, render_ms[0], render_ms[1],
        write_s * 1e3 / a.views as f64
    );
    Ok(())
}

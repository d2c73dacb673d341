//! `fvr demo`: the built-in default job, no input file needed.

use crate::common::{view_attributes, Stopwatch};
use anyhow::{Context, Result};
use fvr_exr::{AttrValue, Compression, Image, PreviewOptions};
use fvr_geometry::ImageGrid;
use fvr_render::{Projector, RenderMode};
use fvr_sh::{GradientOperator, Transfer};
use fvr_spectrum::{forward_sh_bands, forward_volume, SpectrumSource, DEFAULT_KERNEL};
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
    let vol = fvr_phantom::shepp_logan([n; 3], [1.0; 3])?;
    clock.lap(&format!("built the Shepp–Logan phantom ({n}³)"));
    let pad = 2.0;
    let xray = RenderMode::Xray;
    // The contour degree `fvr render --mode contour` would choose at k = 8 (its default
    // tolerance).
    let k = 8;
    let lmax = crate::common::DegreeArgs::default()
        .resolve(Transfer::Contour { k }, crate::common::MAX_RENDER_LMAX)?
        .lmax;
    let contour = RenderMode::Contour { k, lmax };
    // The phantom's edges are one voxel sharp: central differences would turn them into a
    // comb of spectral aliases, so the contours use the smoothed gradient.
    let gradient = GradientOperator::Gaussian { sigma: 1.5 };
    let spectra = [
        (
            "xray",
            xray.clone(),
            forward_volume(&vol, pad, DEFAULT_KERNEL)?,
        ),
        (
            "contour",
            contour.clone(),
            forward_sh_bands(&vol, &gradient, &contour.sh_pairs(), pad, DEFAULT_KERNEL)?,
        ),
    ];
    let p = spectra[0].2.meta().padded;
    clock.lap(&format!(
        "forward FFTs {}x{}x{} ({DEFAULT_KERNEL}, pad {pad}): 1 density band and 15 contour bands (k = 8, L = 4)",
        p[0], p[1], p[2]
    ));
    let projector = Projector::new();
    let grid = ImageGrid::default_for(vol.extent(), vol.spacing(), None)?;
    // A turntable about the head's long axis (z), head up.
    let views = fvr_geometry::turntable(a.views, [0.0, 0.0, 1.0], 0.0)?;
    let mut render_s = [0.0; 2];
    let mut write_s = 0.0;
    for (v, basis) in views.iter().enumerate() {
        let mut line = Vec::new();
        for (m, (name, mode, spec)) in spectra.iter().enumerate() {
            let weights = mode
                .weights(basis, &spec.meta().bands)
                .expect("built for the mode");
            let img = projector.render(spec, &weights, basis, &grid);
            render_s[m] += clock.lap_quiet();
            let mut attrs = view_attributes(basis, &grid);
            attrs.push(("fvrMode".into(), AttrValue::Text(mode.name().into())));
            if let RenderMode::Contour { k, lmax } = mode {
                attrs.push(("fvrK".into(), AttrValue::I32(*k as i32)));
                attrs.push(("fvrLmax".into(), AttrValue::I32(*lmax as i32)));
                attrs.push(("fvrGradient".into(), AttrValue::Text(gradient.to_string())));
            }
            attrs.push(("fvrPad".into(), AttrValue::F64(pad)));
            attrs.push((
                "fvrInterp".into(),
                AttrValue::Text(DEFAULT_KERNEL.to_string()),
            ));
            attrs.push(("fvrFrame".into(), AttrValue::I32(v as i32)));
            let image = Image {
                width: img.width,
                height: img.height,
                data: img.data,
            };
            let exr = a.out.join(format!("shepp-logan-{name}.{v:04}.exr"));
            let png = a.out.join(format!("shepp-logan-{name}.{v:04}.png"));
            fvr_exr::write_exr(&exr, &image, &attrs, Compression::Zip)?;
            fvr_exr::write_png_preview(&png, &image, &PreviewOptions::default())?;
            write_s += clock.lap_quiet();
            line.push(format!("{}  {}", exr.display(), png.display()));
        }
        println!("{}", line.join("  "));
    }
    let per = |s: f64| s * 1e3 / a.views as f64;
    eprintln!(
        "fvr: rendered {} views of {}x{}: {:.1} ms per X-ray view, {:.1} ms per contour view (slice + inverse FFT); {:.1} ms per view writing EXR + PNG",
        a.views,
        grid.width,
        grid.height,
        per(render_s[0]),
        per(render_s[1]),
        per(write_s)
    );
    Ok(())
}

//! `fvr demo`: the built-in default job, no input file needed.

use crate::common::{view_attributes, Stopwatch};
use anyhow::{Context, Result};
use fvr_exr::{AttrValue, Compression, Image, PreviewOptions};
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_render::Projector;
use fvr_spectrum::{forward_volume, SpectrumSource, DEFAULT_KERNEL};
use std::f64::consts::PI;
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
    if a.views == 0 {
        anyhow::bail!("--views must be at least 1");
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create the output directory", a.out.display()))?;
    let mut clock = Stopwatch::new(false);
    let n = a.size;
    let vol = fvr_phantom::shepp_logan([n; 3], [1.0; 3])?;
    clock.lap(&format!("built the Shepp–Logan phantom ({n}³)"));
    let pad = 2.0;
    let spec = forward_volume(&vol, pad, DEFAULT_KERNEL)?;
    let p = spec.meta().padded;
    clock.lap(&format!(
        "forward FFT {}x{}x{} ({DEFAULT_KERNEL}, pad {pad})",
        p[0], p[1], p[2]
    ));
    let projector = Projector::new();
    let grid = ImageGrid::default_for(vol.extent(), vol.spacing(), None)?;
    let mut render_s = 0.0;
    let mut write_s = 0.0;
    for v in 0..a.views {
        // A turntable about the head's long axis (z), rays in the axial plane, head up.
        let angle = 2.0 * PI * v as f64 / a.views as f64;
        let basis = ViewBasis::new([angle.sin(), -angle.cos(), 0.0], Some([0.0, 0.0, 1.0]))?;
        let img = projector.render(&spec, &[1.0], &basis, &grid);
        render_s += clock.lap_quiet();
        let mut attrs = view_attributes(&basis, &grid);
        attrs.push(("fvrMode".into(), AttrValue::Text("xray".into())));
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
        let exr = a.out.join(format!("shepp-logan.{v:04}.exr"));
        let png = a.out.join(format!("shepp-logan.{v:04}.png"));
        fvr_exr::write_exr(&exr, &image, &attrs, Compression::Zip)?;
        fvr_exr::write_png_preview(&png, &image, &PreviewOptions::default())?;
        write_s += clock.lap_quiet();
        println!("{}  {}", exr.display(), png.display());
    }
    eprintln!(
        "fvr: rendered {} views of {}x{}: {:.1} ms per view (slice + inverse FFT), {:.1} ms per view writing EXR + PNG",
        a.views,
        grid.width,
        grid.height,
        render_s * 1e3 / a.views as f64,
        write_s * 1e3 / a.views as f64
    );
    Ok(())
}

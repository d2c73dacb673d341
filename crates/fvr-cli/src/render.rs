//! `fvr render` and `fvr reference`.

use crate::common::{
    check_output_path, check_pad, load_volume, view_attributes, write_outputs, OutputArgs,
    Stopwatch, ViewArgs,
};
use anyhow::Result;
use fvr_exr::{AttrValue, Image};
use fvr_render::Projector;
use fvr_spectrum::{forward_volume, KernelChoice, SpectrumSource, DEFAULT_KERNEL};
use std::path::PathBuf;

/// What a pixel measures.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Line integral of the density (an X-ray-like projection).
    Xray,
}

impl Mode {
    fn name(&self) -> &'static str {
        match self {
            Mode::Xray => "xray",
        }
    }
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Input volume (NRRD, NIfTI, MetaImage).
    pub input: PathBuf,
    #[command(flatten)]
    pub out: OutputArgs,
    #[arg(long, value_enum, default_value = "xray")]
    pub mode: Mode,
    #[command(flatten)]
    pub view: ViewArgs,
    /// Zero-padding factor of the 3D FFT (≥ 1; non-integers allowed).
    #[arg(long, default_value_t = 2.0)]
    pub pad: f64,
    /// Frequency-domain interpolation: es[:W] (exponential of semicircle, width W; default
    /// es:7) or linear (trilinear with sinc² correction).
    #[arg(long, default_value_t = DEFAULT_KERNEL)]
    pub interp: KernelChoice,
    /// No timing messages.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run_render(a: RenderArgs) -> Result<()> {
    check_pad(a.pad)?;
    let basis = a.view.basis()?;
    check_output_path(&a.out.output)?;
    let mut clock = Stopwatch::new(a.quiet);
    let vol = load_volume(&a.input)?;
    let grid = a.view.grid(&vol)?;
    clock.lap(&format!("read {}", a.input.display()));
    let spec = forward_volume(&vol, a.pad, a.interp)?;
    let p = spec.meta().padded;
    clock.lap(&format!("forward FFT {}x{}x{}", p[0], p[1], p[2]));
    let img = Projector::new().render(&spec, &[1.0], &basis, &grid);
    clock.lap(&format!(
        "slice + inverse FFT {}x{}",
        grid.width, grid.height
    ));
    let mut attrs = view_attributes(&basis, &grid);
    attrs.push(("fvrMode".into(), AttrValue::Text(a.mode.name().into())));
    attrs.push(("fvrPad".into(), AttrValue::F64(a.pad)));
    attrs.push(("fvrInterp".into(), AttrValue::Text(a.interp.to_string())));
    attrs.push(("fvrMethod".into(), AttrValue::Text("fourier".into())));
    write_outputs(
        &a.out,
        Image {
            width: img.width,
            height: img.height,
            data: img.data,
        },
        &attrs,
    )?;
    clock.lap(&format!("wrote {}", a.out.output.display()));
    Ok(())
}

#[derive(clap::Args)]
pub struct ReferenceArgs {
    /// Input volume.
    pub input: PathBuf,
    #[command(flatten)]
    pub out: OutputArgs,
    #[arg(long, value_enum, default_value = "xray")]
    pub mode: Mode,
    #[command(flatten)]
    pub view: ViewArgs,
    /// Ray-marching step in voxels of the smallest spacing (at most 0.25).
    #[arg(long, default_value_t = 0.25)]
    pub step: f64,
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run_reference(a: ReferenceArgs) -> Result<()> {
    if !(a.step > 0.0 && a.step <= fvr_reference::MAX_STEP_VOXELS) {
        anyhow::bail!(
            "--step must be in (0, {}] voxels, got {}",
            fvr_reference::MAX_STEP_VOXELS,
            a.step
        );
    }
    let basis = a.view.basis()?;
    check_output_path(&a.out.output)?;
    let mut clock = Stopwatch::new(a.quiet);
    let vol = load_volume(&a.input)?;
    let grid = a.view.grid(&vol)?;
    clock.lap(&format!("read {}", a.input.display()));
    let img = fvr_reference::project(&vol, &basis, &grid, a.step);
    clock.lap(&format!("ray marching {}x{}", grid.width, grid.height));
    let mut attrs = view_attributes(&basis, &grid);
    attrs.push(("fvrMode".into(), AttrValue::Text(a.mode.name().into())));
    attrs.push(("fvrMethod".into(), AttrValue::Text("reference".into())));
    attrs.push(("fvrStep".into(), AttrValue::F64(a.step)));
    let data = img.iter().map(|&v| v as f32).collect();
    write_outputs(
        &a.out,
        Image {
            width: grid.width,
            height: grid.height,
            data,
        },
        &attrs,
    )?;
    clock.lap(&format!("wrote {}", a.out.output.display()));
    Ok(())
}

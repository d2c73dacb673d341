//! `fvr phantom`.

use crate::common::check_output_path;
use anyhow::{bail, Result};
use fvr_phantom::PhantomKind;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct PhantomArgs {
    /// shepp-logan, gaussians or sphere.
    pub kind: PhantomKind,
    /// N (cube) or NXxNYxNZ.
    #[arg(long, default_value = "128")]
    pub size: String,
    /// Voxel spacing SX,SY,SZ (or one value for all axes).
    #[arg(long, default_value = "1")]
    pub spacing: String,
    /// Seed of the `gaussians` mixture.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output NRRD file.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Parses `N` or `NXxNYxNZ`.
pub fn parse_dims(s: &str) -> Result<[usize; 3]> {
    let parts: Vec<&str> = s.split(['x', 'X']).collect();
    let nums: Vec<usize> = parts
        .iter()
        .map(|p| p.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            anyhow::anyhow!("--size {s:?}: expected N or NXxNYxNZ with positive integers")
        })?;
    let dims = match nums.as_slice() {
        [n] => [*n; 3],
        [x, y, z] => [*x, *y, *z],
        _ => bail!("--size {s:?}: expected N or NXxNYxNZ"),
    };
    if dims.contains(&0) || dims.iter().any(|&d| d > 4096) {
        bail!("--size {s:?}: every size must be in 1..=4096");
    }
    Ok(dims)
}

fn parse_spacing(s: &str) -> Result<[f64; 3]> {
    let nums: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("--spacing {s:?}: expected S or SX,SY,SZ"))?;
    let sp = match nums.as_slice() {
        [v] => [*v; 3],
        [x, y, z] => [*x, *y, *z],
        _ => bail!("--spacing {s:?}: expected S or SX,SY,SZ"),
    };
    if sp.iter().any(|v| !v.is_finite() || *v <= 0.0) {
        bail!("--spacing {s:?}: spacings must be positive");
    }
    Ok(sp)
}

pub fn run(a: PhantomArgs) -> Result<()> {
    let dims = parse_dims(&a.size)?;
    let spacing = parse_spacing(&a.spacing)?;
    check_output_path(&a.output)?;
    let vol = fvr_phantom::build(a.kind, dims, spacing, a.seed)?;
    fvr_volume::nrrd::write(&a.output, &vol)?;
    eprintln!(
        "fvr: wrote {} ({}x{}x{} voxels)",
        a.output.display(),
        dims[0],
        dims[1],
        dims[2]
    );
    Ok(())
}

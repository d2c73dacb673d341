//! `fvr coeffs`: the transfer coefficients f_l0 and how much of the function they capture.

use crate::common::DegreeArgs;
use anyhow::Result;
use fvr_sh::{Transfer, TransferSeries};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransferName {
    /// sin^{2k} θ (contours).
    Contour,
    /// max(cos θ, 0) (diffuse shading).
    Shaded,
}

#[derive(clap::Args)]
pub struct CoeffsArgs {
    /// Which transfer function.
    #[arg(long, value_enum, default_value = "contour")]
    pub transfer: TransferName,
    /// Contour sharpness k.
    #[arg(long, default_value_t = 8)]
    pub k: u32,
    // --lmax / --tolerance, with the defaults of `render`.
    #[command(flatten)]
    pub degree: DegreeArgs,
    /// Window on the degrees (none, lanczos, fejer): the coefficients printed are f_l0·σ_l.
    #[arg(long, default_value_t = fvr_sh::ShWindow::None)]
    pub sh_window: fvr_sh::ShWindow,
    /// One JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: CoeffsArgs) -> Result<()> {
    fvr::check_k(a.k)?;
    let transfer = match a.transfer {
        TransferName::Contour => Transfer::Contour { k: a.k },
        TransferName::Shaded => Transfer::ClampedCosine,
    };
    let degree = a.degree.request().resolve(transfer, fvr_sh::MAX_LMAX)?;
    let lmax = degree.lmax;
    let series = TransferSeries::windowed(transfer, lmax, a.sh_window);
    let minimum = series.relative_minimum();
    let energy = series.energy();
    let captured = series.captured(lmax);
    let fraction = series.captured_fraction(lmax);
    let norm_fraction = series.captured_norm_fraction(lmax);
    let bands = fvr_sh::needed_bands(&series, lmax).len();
    if a.json {
        let coeffs: Vec<serde_json::Value> = (0..=lmax)
            .map(|l| serde_json::json!({"l": l, "f_l0": series.coeff(l)}))
            .collect();
        let out = serde_json::json!({
            "transfer": match transfer { Transfer::Contour { .. } => "contour", Transfer::ClampedCosine => "shaded" },
            "k": matches!(transfer, Transfer::Contour { .. }).then_some(a.k),
            "lmax": lmax,
            "coefficients": coeffs,
            "energy": energy,
            "captured": captured,
            "captured_fraction": fraction,
            "captured_norm_fraction": norm_fraction,
            "residual": energy - captured,
            "window": a.sh_window.name(),
            "relative_minimum": minimum,
            "spectra": bands,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    let what = match transfer {
        Transfer::Contour { k } => format!("contour, k = {k}"),
        Transfer::ClampedCosine => "diffuse shading".to_string(),
    };
    println!(
        "transfer {} ({what}), L = {lmax} ({})",
        fvr::transfer_name(transfer),
        degree.reason()
    );
    println!("{:>4}  {:>24}", "l", "f_l0");
    for l in 0..=lmax {
        println!("{l:>4}  {:>24.16e}", series.coeff(l));
    }
    println!("energy F = ∫ f² dΩ        = {energy:.12}");
    println!("captured Σ f_l0² (l ≤ L)  = {captured:.12}");
    println!("captured energy fraction  = {:.2} %", 100.0 * fraction);
    println!(
        "captured norm fraction    = {:.2} % (‖f_L‖ / ‖f‖, what --tolerance bounds)",
        100.0 * norm_fraction
    );
    println!("residual F − captured     = {:.12}", energy - captured);
    println!("spectra needed            = {bands}");
    println!(
        "series window             = {} (minimum of f_L: {:+.2} % of max f)",
        a.sh_window,
        100.0 * minimum
    );
    Ok(())
}

//! What a pixel measures, and which spectra that needs ("model only what a scene requires"):
//! the modes, the bands each reads (in canonical order) and their per-view weights. How each
//! band is filled is [`crate::bands`].

use crate::{needed_bands, view_weights, ShWindow, Transfer, TransferSeries};
use fvr_core::{sh_band, Band, Vec3, DEPTH_CUE_BANDS};
use fvr_geometry::ViewBasis;

/// A rendering mode with everything that decides its bands and per-view weights.
#[derive(Clone, Debug, PartialEq)]
pub enum RenderMode {
    /// Line integral of the density: one band, weight 1.
    Xray,
    /// Depth-cued line integral ∫ (a + b·s)·ρ dt, s = x·f the signed distance along the view
    /// from the plane through the origin (Totsuka & Levoy): the density and its three first
    /// moments.
    DepthCued { a: f64, b: f64 },
    /// The contour extraction of Nagy, Novotni & Klein (eq. 9–10): ∫ |∇ρ|²·Σ_{l≤L} f_l0·
    /// Y_l0(θ) along the ray, f = sin^{2k} θ, θ between the gradient and the view.
    Contour {
        k: u32,
        lmax: usize,
        window: ShWindow,
    },
    /// Diffuse shading (Entezari et al., eq. 7): ∫ |∇ρ|²·max(n·ℓ, 0) along the ray with the
    /// clamped cosine expanded to degree L, n = −∇ρ/|∇ρ| the outward surface normal of a
    /// bright object and ℓ the unit direction toward the light.
    Shaded {
        light: Vec3,
        lmax: usize,
        window: ShWindow,
    },
}

impl RenderMode {
    /// The mode's name as the CLI and the EXR header spell it.
    pub fn name(&self) -> &'static str {
        match self {
            RenderMode::Xray | RenderMode::DepthCued { .. } => "xray",
            RenderMode::Contour { .. } => "contour",
            RenderMode::Shaded { .. } => "shaded",
        }
    }

    /// The transfer series of an SH mode.
    pub fn series(&self) -> Option<TransferSeries> {
        match *self {
            RenderMode::Xray | RenderMode::DepthCued { .. } => None,
            RenderMode::Contour { k, lmax, window } => Some(TransferSeries::windowed(
                Transfer::Contour { k },
                lmax,
                window,
            )),
            RenderMode::Shaded { lmax, window, .. } => Some(TransferSeries::windowed(
                Transfer::ClampedCosine,
                lmax,
                window,
            )),
        }
    }

    /// The (l, m) pairs an SH mode needs: only degrees whose coefficient is non-zero.
    pub fn sh_pairs(&self) -> Vec<(usize, isize)> {
        match (self.series(), self) {
            (Some(s), RenderMode::Contour { lmax, .. } | RenderMode::Shaded { lmax, .. }) => {
                needed_bands(&s, *lmax)
            }
            _ => Vec::new(),
        }
    }

    /// The bands this mode reads.
    pub fn bands(&self) -> Vec<Band> {
        match self {
            RenderMode::Xray => vec![Band::Density],
            RenderMode::DepthCued { .. } => DEPTH_CUE_BANDS.to_vec(),
            _ => self
                .sh_pairs()
                .into_iter()
                .map(|(l, m)| sh_band(l, m))
                .collect(),
        }
    }

    /// Per-band weights for a view, aligned with `store_bands` (the bands of the spectrum
    /// being read, which may hold more than this mode needs: those get weight 0).
    ///
    /// Returns None when the spectrum lacks a band the mode needs.
    pub fn weights(&self, basis: &ViewBasis, store_bands: &[Band]) -> Option<Vec<f32>> {
        let w = self.weights_f64(basis, store_bands)?;
        Some(w.into_iter().map(|w| w as f32).collect())
    }

    /// [`RenderMode::weights`] in f64, before the rounding to the slicer's f32.
    pub fn weights_f64(&self, basis: &ViewBasis, store_bands: &[Band]) -> Option<Vec<f64>> {
        let mut out = vec![0.0f64; store_bands.len()];
        let place = |out: &mut Vec<f64>, band: Band, w: f64| -> Option<()> {
            let i = store_bands.iter().position(|b| *b == band)?;
            out[i] = w;
            Some(())
        };
        match self {
            RenderMode::Xray => place(&mut out, Band::Density, 1.0)?,
            RenderMode::DepthCued { a, b } => {
                place(&mut out, Band::Density, *a)?;
                for axis in 0..3u8 {
                    place(
                        &mut out,
                        Band::Moment { axis },
                        b * basis.forward[axis as usize],
                    )?;
                }
            }
            RenderMode::Contour { .. } | RenderMode::Shaded { .. } => {
                let series = self.series().expect("SH modes have a series");
                let pairs = self.sh_pairs();
                // Contours weight by the view direction (even in it); shading by the light,
                // negated because the bands hold Y_lm(+∇ρ/|∇ρ|) while the lit side is the
                // outward normal −∇ρ: max(−n̂·ℓ, 0) = max(n̂·(−ℓ), 0).
                let dir = match self {
                    RenderMode::Shaded { light, .. } => [-light[0], -light[1], -light[2]],
                    _ => basis.forward,
                };
                let w = view_weights(&series, &pairs, dir);
                for (&(l, m), wv) in pairs.iter().zip(w) {
                    place(&mut out, sh_band(l, m), wv)?;
                }
            }
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contour_needs_even_bands_only() {
        let m = RenderMode::Contour {
            k: 8,
            lmax: 4,
            window: ShWindow::None,
        };
        assert_eq!(m.bands().len(), 15);
        let m = RenderMode::Contour {
            k: 8,
            lmax: 6,
            window: ShWindow::None,
        };
        assert_eq!(m.bands().len(), 28);
        let s = RenderMode::Shaded {
            light: [0.0, 0.0, 1.0],
            lmax: 2,
            window: ShWindow::None,
        };
        assert_eq!(s.bands().len(), 9, "clamped cosine keeps l = 0, 1, 2");
        assert_eq!(RenderMode::Xray.bands(), vec![Band::Density]);
    }

    #[test]
    fn superset_stores_serve_smaller_requests() {
        let big = RenderMode::Contour {
            k: 8,
            lmax: 6,
            window: ShWindow::None,
        }
        .bands();
        let basis = ViewBasis::new([0.3, 0.2, 1.0], None).unwrap();
        let small = RenderMode::Contour {
            k: 8,
            lmax: 4,
            window: ShWindow::None,
        };
        let w = small.weights(&basis, &big).unwrap();
        assert_eq!(w.len(), 28);
        // A generic view gives every Y_lm(v) ≠ 0: exactly the 15 bands of L = 4 carry weight.
        assert_eq!(w.iter().filter(|v| **v != 0.0).count(), 15);
        for (b, wv) in big.iter().zip(&w) {
            if let Band::Sh { l: 6, .. } = b {
                assert_eq!(*wv, 0.0);
            }
        }
        // The other way round the store lacks bands.
        let small_bands = small.bands();
        assert!(RenderMode::Contour {
            k: 8,
            lmax: 6,
            window: ShWindow::None
        }
        .weights(&basis, &small_bands)
        .is_none());
        assert!(RenderMode::Xray.weights(&basis, &small_bands).is_none());
    }
}

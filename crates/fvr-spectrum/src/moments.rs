//! The density and its first moments x·ρ, y·ρ, z·ρ for depth cueing (Totsuka & Levoy 1993):
//! ∫ (A + B·s)·ρ dt along a ray with s = x·f the signed distance from the plane through the
//! origin is `A·P[ρ] + B·Σ_d f_d·P[x_d·ρ]`, so four spectra serve every view and every A, B.

use crate::{forward_bands, Band, HalfSpectrum, KernelChoice, SpectrumError};
use fvr_volume::Volume;

/// The bands of a depth-cued X-ray spectrum, in storage order.
pub const DEPTH_CUE_BANDS: [Band; 4] = [
    Band::Density,
    Band::Moment { axis: 0 },
    Band::Moment { axis: 1 },
    Band::Moment { axis: 2 },
];

/// The half spectrum of ρ, x·ρ, y·ρ and z·ρ (world coordinates of the voxel centres).
pub fn forward_moment_bands(
    vol: &Volume,
    pad: f64,
    kernel: KernelChoice,
) -> Result<HalfSpectrum, SpectrumError> {
    let dims = vol.dims();
    let plane = dims[0] * dims[1];
    let data = vol.data();
    forward_bands(
        dims,
        vol.spacing(),
        pad,
        kernel.kernel(pad),
        &DEPTH_CUE_BANDS,
        |k, out| {
            let src = &data[k * plane..(k + 1) * plane];
            let (density, rest) = out.split_at_mut(plane);
            density.copy_from_slice(src);
            for (axis, band) in rest.chunks_mut(plane).enumerate() {
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        let x = vol.voxel_centre(i, j, k)[axis];
                        band[i + dims[0] * j] = (x * src[i + dims[0] * j] as f64) as f32;
                    }
                }
            }
        },
    )
}

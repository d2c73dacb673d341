//! [`Volume`]: the dense scalar grid every stage consumes.

/// A volume that violates an invariant (zero size, sample count mismatch, bad spacing).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("invalid volume: {0}")]
pub struct InvalidVolume(pub String);

/// A dense scalar volume in the coordinate contract of `formats/geometry.md`.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume {
    dims: [usize; 3],
    spacing: [f64; 3],
    data: Vec<f32>,
}

impl Volume {
    /// Builds a volume from samples in x-fastest order.
    ///
    /// Fails when a dimension is zero, when `data.len()` is not the product of the dims, or when
    /// a spacing is not finite and positive.
    pub fn new(dims: [usize; 3], spacing: [f64; 3], data: Vec<f32>) -> Result<Self, InvalidVolume> {
        if dims.contains(&0) {
            return Err(InvalidVolume(format!(
                "volume dimensions must be positive, got {}x{}x{}",
                dims[0], dims[1], dims[2]
            )));
        }
        let n = dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| InvalidVolume("volume dimensions overflow".into()))?;
        if n != data.len() {
            return Err(InvalidVolume(format!(
                "volume of {}x{}x{} needs {} samples, got {}",
                dims[0],
                dims[1],
                dims[2],
                n,
                data.len()
            )));
        }
        if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(InvalidVolume(format!(
                "voxel spacing must be finite and positive, got {:?}",
                spacing
            )));
        }
        Ok(Volume {
            dims,
            spacing,
            data,
        })
    }

    /// Builds a volume by evaluating `f(i, j, k)` at every voxel.
    pub fn from_fn(
        dims: [usize; 3],
        spacing: [f64; 3],
        mut f: impl FnMut(usize, usize, usize) -> f32,
    ) -> Result<Self, InvalidVolume> {
        let mut data = Vec::with_capacity(dims.iter().product());
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    data.push(f(i, j, k));
                }
            }
        }
        Volume::new(dims, spacing, data)
    }

    /// Number of voxels along x, y and z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Voxel spacing along x, y and z in world units.
    pub fn spacing(&self) -> [f64; 3] {
        self.spacing
    }

    /// The samples, x fastest.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// Mutable access to the samples, x fastest.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Consumes the volume and returns its samples.
    pub fn into_data(self) -> Vec<f32> {
        self.data
    }

    /// Linear index of voxel (i, j, k).
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Sample at voxel (i, j, k).
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> f32 {
        self.data[self.index(i, j, k)]
    }

    /// World position of the centre of voxel (i, j, k): `(i − (Nx−1)/2)·sx` and likewise.
    pub fn voxel_centre(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        let idx = [i, j, k];
        std::array::from_fn(|d| {
            (idx[d] as f64 - (self.dims[d] as f64 - 1.0) / 2.0) * self.spacing[d]
        })
    }

    /// Volume of one voxel in world units cubed.
    pub fn voxel_volume(&self) -> f64 {
        self.spacing.iter().product()
    }

    /// ∫ρ over the volume, with ρ the sum of voxel samples times the voxel volume (f64 sum).
    pub fn integral(&self) -> f64 {
        self.data.iter().map(|&v| v as f64).sum::<f64>() * self.voxel_volume()
    }

    /// Smallest and largest sample (NaN samples are skipped).
    pub fn value_range(&self) -> (f32, f32) {
        self.data
            .iter()
            .filter(|v| !v.is_nan())
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }

    /// Physical extent (Nd·sd) along each axis.
    pub fn extent(&self) -> [f64; 3] {
        std::array::from_fn(|d| self.dims[d] as f64 * self.spacing[d])
    }
}

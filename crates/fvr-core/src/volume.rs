//! [`Volume`]: the dense scalar grid every stage consumes.

/// A volume that violates an invariant (zero size, sample count mismatch, bad spacing).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("invalid volume: {0}")]
pub struct InvalidVolume(pub String);

/// The NaN and ±Inf samples of a run of f32 samples ([`NonFinite::census`]): how many, and
/// the first of them. Censuses of consecutive runs merge ([`NonFinite::merge`]), so a reader
/// that streams planes counts them as it goes.
#[derive(Clone, Copy, Debug)]
pub struct NonFinite {
    /// NaN samples.
    pub nan: u64,
    /// +Inf and −Inf samples (a finite value beyond f32's range read from a wider type, or
    /// scaled past it, is one of these).
    pub inf: u64,
    /// Index (x fastest, over the whole volume) of the first non-finite sample.
    pub first: u64,
    /// Its value (NaN, +Inf or −Inf).
    pub first_value: f32,
}

/// Equal censuses: the same counts and the same first sample (its value compared by bits, so a
/// census whose first sample is NaN equals itself).
impl PartialEq for NonFinite {
    fn eq(&self, o: &Self) -> bool {
        (self.nan, self.inf, self.first, self.first_value.to_bits())
            == (o.nan, o.inf, o.first, o.first_value.to_bits())
    }
}

impl NonFinite {
    /// The census of `data`, whose first sample has index `offset`; `None` when every sample
    /// is finite.
    pub fn census(data: &[f32], offset: u64) -> Option<NonFinite> {
        // One pass of a branch-free test first: almost every volume is all finite.
        if data.iter().all(|v| v.is_finite()) {
            return None;
        }
        let mut out: Option<NonFinite> = None;
        for (i, &v) in data.iter().enumerate() {
            if v.is_finite() {
                continue;
            }
            let c = out.get_or_insert(NonFinite {
                nan: 0,
                inf: 0,
                first: offset + i as u64,
                first_value: v,
            });
            if v.is_nan() {
                c.nan += 1;
            } else {
                c.inf += 1;
            }
        }
        out
    }

    /// The census of `self`'s run followed by `later`'s.
    pub fn merge(a: Option<NonFinite>, later: Option<NonFinite>) -> Option<NonFinite> {
        match (a, later) {
            (Some(a), Some(b)) => Some(NonFinite {
                nan: a.nan + b.nan,
                inf: a.inf + b.inf,
                ..a
            }),
            (a, b) => a.or(b),
        }
    }

    /// Non-finite samples in all.
    pub fn count(&self) -> u64 {
        self.nan + self.inf
    }

    /// The first one's voxel (i, j, k) in a volume of `dims`.
    pub fn first_voxel(&self, dims: [usize; 3]) -> [u64; 3] {
        let (nx, ny) = (dims[0].max(1) as u64, dims[1].max(1) as u64);
        [
            self.first % nx,
            (self.first / nx) % ny,
            self.first / (nx * ny),
        ]
    }

    /// "3 non-finite samples (2 NaN, 1 ±Inf); the first at voxel (4, 0, 2) is NaN".
    pub fn describe(&self, dims: [usize; 3]) -> String {
        let [i, j, k] = self.first_voxel(dims);
        format!(
            "{} non-finite sample{} ({} NaN, {} ±Inf); the first, at voxel ({i}, {j}, {k}), is {}",
            self.count(),
            if self.count() == 1 { "" } else { "s" },
            self.nan,
            self.inf,
            self.first_value
        )
    }
}

/// Statistics of a run of samples, gathered one chunk at a time (so a volume can be described
/// without holding it): how many, their range and their [`NonFinite`] census.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleStats {
    /// Samples seen.
    pub count: u64,
    /// Smallest sample, NaN skipped (+Inf when there is none).
    pub min: f32,
    /// Largest sample, NaN skipped (−Inf when there is none).
    pub max: f32,
    /// The NaN and ±Inf samples; `None` when all were finite.
    pub non_finite: Option<NonFinite>,
}

impl Default for SampleStats {
    fn default() -> Self {
        SampleStats {
            count: 0,
            min: f32::INFINITY,
            max: f32::NEG_INFINITY,
            non_finite: None,
        }
    }
}

impl SampleStats {
    /// The statistics of `data`.
    pub fn of(data: &[f32]) -> SampleStats {
        let mut s = SampleStats::default();
        s.add(data);
        s
    }

    /// Adds the samples that follow those seen so far.
    pub fn add(&mut self, run: &[f32]) {
        self.non_finite = NonFinite::merge(self.non_finite, NonFinite::census(run, self.count));
        for &v in run {
            if !v.is_nan() {
                self.min = self.min.min(v);
                self.max = self.max.max(v);
            }
        }
        self.count += run.len() as u64;
    }
}

/// Samples held by another owner that keeps them alive and unchanged for as long as it
/// lives (a numpy array the Python binding references), shared by a [`Volume`] without a
/// copy ([`Volume::from_shared`]).
pub trait SharedSamples: Send + Sync {
    /// The samples, x fastest.
    fn samples(&self) -> &[f32];
}

/// A volume's samples: its own, or shared with their owner.
#[derive(Clone)]
enum Samples {
    Owned(Vec<f32>),
    Shared(std::sync::Arc<dyn SharedSamples>),
}

impl Samples {
    fn as_slice(&self) -> &[f32] {
        match self {
            Samples::Owned(v) => v,
            Samples::Shared(s) => s.samples(),
        }
    }
}

/// A dense scalar volume in the coordinate contract of `formats/geometry.md`.
///
/// It owns its samples, or shares them with another owner ([`Volume::from_shared`]): then
/// the first mutable access ([`Volume::data_mut`], [`Volume::into_data`]) copies them.
#[derive(Clone)]
pub struct Volume {
    dims: [usize; 3],
    spacing: [f64; 3],
    data: Samples,
}

impl std::fmt::Debug for Volume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Volume")
            .field("dims", &self.dims)
            .field("spacing", &self.spacing)
            .field("shared", &self.is_shared())
            .field("data", &self.data())
            .finish()
    }
}

impl PartialEq for Volume {
    fn eq(&self, other: &Self) -> bool {
        self.dims == other.dims && self.spacing == other.spacing && self.data() == other.data()
    }
}

impl Volume {
    /// Builds a volume from samples in x-fastest order.
    ///
    /// Fails when a dimension is zero, when `data.len()` is not the product of the dims, or when
    /// a spacing is not finite and positive.
    pub fn new(dims: [usize; 3], spacing: [f64; 3], data: Vec<f32>) -> Result<Self, InvalidVolume> {
        Self::check(dims, spacing, data.len())?;
        Ok(Volume {
            dims,
            spacing,
            data: Samples::Owned(data),
        })
    }

    /// A volume over samples shared with their owner, without a copy: as [`Volume::new`] for
    /// `samples.samples()`. The owner must not change them while the volume lives.
    pub fn from_shared(
        dims: [usize; 3],
        spacing: [f64; 3],
        samples: std::sync::Arc<dyn SharedSamples>,
    ) -> Result<Self, InvalidVolume> {
        Self::check(dims, spacing, samples.samples().len())?;
        Ok(Volume {
            dims,
            spacing,
            data: Samples::Shared(samples),
        })
    }

    /// The same samples (owned or shared, not copied) with the voxel spacing `spacing`.
    pub fn with_spacing(mut self, spacing: [f64; 3]) -> Result<Self, InvalidVolume> {
        Self::check(self.dims, spacing, self.data().len())?;
        self.spacing = spacing;
        Ok(self)
    }

    /// Whether the samples are shared with another owner (not yet copied).
    pub fn is_shared(&self) -> bool {
        matches!(self.data, Samples::Shared(_))
    }

    fn check(dims: [usize; 3], spacing: [f64; 3], len: usize) -> Result<(), InvalidVolume> {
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
        if n != len {
            return Err(InvalidVolume(format!(
                "volume of {}x{}x{} needs {} samples, got {}",
                dims[0], dims[1], dims[2], n, len
            )));
        }
        if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(InvalidVolume(format!(
                "voxel spacing must be finite and positive, got {:?}",
                spacing
            )));
        }
        Ok(())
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
        self.data.as_slice()
    }

    /// Mutable access to the samples, x fastest (shared samples are copied first).
    pub fn data_mut(&mut self) -> &mut [f32] {
        if let Samples::Shared(s) = &self.data {
            self.data = Samples::Owned(s.samples().to_vec());
        }
        match &mut self.data {
            Samples::Owned(v) => v,
            Samples::Shared(_) => unreachable!("copied above"),
        }
    }

    /// Consumes the volume and returns its samples (a copy of shared ones).
    pub fn into_data(self) -> Vec<f32> {
        match self.data {
            Samples::Owned(v) => v,
            Samples::Shared(s) => s.samples().to_vec(),
        }
    }

    /// Linear index of voxel (i, j, k).
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Sample at voxel (i, j, k).
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> f32 {
        self.data()[self.index(i, j, k)]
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
        self.data().iter().map(|&v| v as f64).sum::<f64>() * self.voxel_volume()
    }

    /// Its NaN and ±Inf samples, if any ([`NonFinite::census`]).
    pub fn non_finite(&self) -> Option<NonFinite> {
        NonFinite::census(self.data(), 0)
    }

    /// Smallest and largest sample (NaN samples are skipped; see [`SampleStats`]).
    pub fn value_range(&self) -> (f32, f32) {
        let s = SampleStats::of(self.data());
        (s.min, s.max)
    }

    /// Physical extent (Nd·sd) along each axis.
    pub fn extent(&self) -> [f64; 3] {
        std::array::from_fn(|d| self.dims[d] as f64 * self.spacing[d])
    }
}

#[cfg(test)]
mod tests {
    use super::{NonFinite, SharedSamples, Volume};

    struct Owner(Vec<f32>);
    impl SharedSamples for Owner {
        fn samples(&self) -> &[f32] {
            &self.0
        }
    }

    /// A shared volume reads its owner's samples in place, equals the owned volume of the same
    /// samples, is checked as `new` checks, and copies on the first mutable access only.
    #[test]
    fn shared_samples_are_read_in_place_and_copied_on_write() {
        let owner = std::sync::Arc::new(Owner((0..24).map(|i| i as f32).collect()));
        let ptr = owner.0.as_ptr();
        let mut v = Volume::from_shared([2, 3, 4], [1.0, 0.5, 2.0], owner.clone()).unwrap();
        assert!(v.is_shared());
        assert_eq!(v.data().as_ptr(), ptr, "no copy");
        let owned = Volume::new([2, 3, 4], [1.0, 0.5, 2.0], owner.0.clone()).unwrap();
        assert_eq!(v, owned);
        assert_eq!(v.get(1, 2, 3), 23.0);
        assert_eq!(v.clone().into_data(), owner.0);
        let respaced = v.clone().with_spacing([3.0; 3]).unwrap();
        assert_eq!(
            (respaced.data().as_ptr(), respaced.spacing()),
            (ptr, [3.0; 3])
        );
        v.data_mut()[0] = -1.0;
        assert!(!v.is_shared());
        assert_eq!(
            (v.data()[0], owner.0[0]),
            (-1.0, 0.0),
            "the owner's samples untouched"
        );
        assert!(Volume::from_shared([5, 5, 1], [1.0; 3], owner.clone()).is_err());
        assert!(Volume::from_shared([2, 3, 4], [0.0, 1.0, 1.0], owner).is_err());
    }

    #[test]
    fn stats_gathered_in_chunks_equal_stats_of_the_whole() {
        let mut data: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.37).sin() * 50.0).collect();
        data[3] = f32::NAN;
        data[517] = f32::INFINITY;
        data[998] = f32::NAN;
        let whole = super::SampleStats::of(&data);
        let mut chunked = super::SampleStats::default();
        for c in data.chunks(97) {
            chunked.add(c);
        }
        assert_eq!(whole, chunked);
        assert_eq!(whole.count, 1000);
        assert_eq!(whole.max, f32::INFINITY);
        let nf = whole.non_finite.unwrap();
        assert_eq!((nf.nan, nf.inf, nf.first), (2, 1, 3));
        let finite_min = data
            .iter()
            .filter(|v| v.is_finite())
            .fold(f32::MAX, |a, &b| a.min(b));
        assert_eq!(whole.min, finite_min);
    }

    #[test]
    fn census_counts_and_locates_non_finite_samples_across_runs() {
        let mut data = vec![1.0f32; 24];
        data[7] = f32::NAN;
        data[9] = f32::NEG_INFINITY;
        data[20] = f32::NAN;
        let v = Volume::new([2, 3, 4], [1.0; 3], data.clone()).unwrap();
        let c = v.non_finite().expect("three non-finite samples");
        assert_eq!((c.nan, c.inf, c.first), (2, 1, 7));
        assert!(c.first_value.is_nan());
        assert_eq!(c.first_voxel([2, 3, 4]), [1, 0, 1]);
        assert!(c
            .describe([2, 3, 4])
            .starts_with("3 non-finite samples (2 NaN, 1 ±Inf)"));
        // Streamed in two runs, the census is the same.
        let a = NonFinite::census(&data[..8], 0);
        let b = NonFinite::census(&data[8..], 8);
        assert_eq!(NonFinite::merge(a, b), Some(c));
        assert_eq!(NonFinite::merge(None, b).unwrap().first, 9);
        let finite = Volume::new([2, 3, 4], [1.0; 3], vec![f32::MAX; 24]).unwrap();
        assert_eq!(finite.non_finite(), None);
    }
}

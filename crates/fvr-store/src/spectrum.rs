//! A store opened for rendering: loaded whole into memory when it fits the budget, otherwise
//! read through the memory map and the brick cache.

use crate::cache::BrickData;
use crate::error::Result;
use crate::format::Manifest;
use crate::reader::{RowRef, SpectrumStore};
use fvr_spectrum::{Band, HalfSpectrum, SpectrumMeta, SpectrumSource};
use rustfft::num_complex::Complex32;
use std::path::Path;

/// A spectrum from a store file, in memory or mapped.
pub struct Spectrum {
    manifest: Manifest,
    body: Body,
}

enum Body {
    Memory(HalfSpectrum),
    Mapped(Box<SpectrumStore>),
}

/// A row of a [`Spectrum`].
pub enum SpectrumRow<'a> {
    Slice(&'a [Complex32]),
    Brick(RowRef),
}

impl std::ops::Deref for SpectrumRow<'_> {
    type Target = [Complex32];
    #[inline]
    fn deref(&self) -> &[Complex32] {
        match self {
            SpectrumRow::Slice(s) => s,
            SpectrumRow::Brick(r) => r,
        }
    }
}

/// A row group of a [`Spectrum`]: everything, or one brick.
pub enum SpectrumGroup<'a> {
    Slice(&'a [Complex32]),
    Brick(BrickData),
}

impl std::ops::Deref for SpectrumGroup<'_> {
    type Target = [Complex32];
    #[inline]
    fn deref(&self) -> &[Complex32] {
        match self {
            SpectrumGroup::Slice(s) => s,
            SpectrumGroup::Brick(b) => b,
        }
    }
}

/// How [`Spectrum::open_with`] reads a store.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Load {
    /// Decoded whole into memory when that fits the budget (rows are then plain slices, the
    /// fastest for many views), else mapped with a brick cache.
    #[default]
    Auto,
    /// Mapped with a brick cache whatever its size: a render decodes only the bricks its
    /// slices touch (a view's thin slab of a large store), within the budget.
    Lazy,
}

impl Spectrum {
    /// Opens `path`: decoded whole into memory if that takes at most `memory` bytes (rows are
    /// then plain slices, the fastest to render), else mapped with a brick cache of `memory`
    /// bytes. Every brick is checksummed when decoded.
    pub fn open(path: &Path, memory: u64) -> Result<Self> {
        Self::open_with(path, memory, Load::Auto)
    }

    /// [`open`](Self::open), read as `load` asks.
    pub fn open_with(path: &Path, memory: u64, load: Load) -> Result<Self> {
        Self::open_for(path, memory, load, None)
    }

    /// [`open_with`](Self::open_with), reading only the band groups of the store that hold
    /// any of `bands` ([`SpectrumStore::open_selecting`]; every band when None): an X-ray
    /// view of a store of X-ray and contour bands decodes (and loads whole, when it fits)
    /// only the density's bricks.
    pub fn open_for(path: &Path, memory: u64, load: Load, bands: Option<&[Band]>) -> Result<Self> {
        let cache = usize::try_from(memory).unwrap_or(usize::MAX);
        let store = SpectrumStore::open_selecting(path, cache, bands)?;
        if load == Load::Auto && store.decoded_bytes() <= memory {
            Ok(Spectrum {
                manifest: store.manifest().clone(),
                body: Body::Memory(store.load()?),
            })
        } else {
            Ok(Self::mapped(store))
        }
    }

    /// Wraps an opened store (always read through its cache).
    pub fn mapped(store: SpectrumStore) -> Self {
        Spectrum {
            manifest: store.manifest().clone(),
            body: Body::Mapped(Box::new(store)),
        }
    }

    /// How the store was made.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Whether the whole spectrum is in memory.
    pub fn in_memory(&self) -> bool {
        matches!(self.body, Body::Memory(_))
    }

    /// The mapped store, if the spectrum is read through one.
    pub fn store(&self) -> Option<&SpectrumStore> {
        match &self.body {
            Body::Mapped(s) => Some(s),
            Body::Memory(_) => None,
        }
    }

    /// Err if a render read a corrupt brick (whose rows were NaN): call after every render.
    pub fn check(&self) -> Result<()> {
        match &self.body {
            Body::Mapped(s) => s.check(),
            Body::Memory(_) => Ok(()),
        }
    }
}

impl SpectrumSource for Spectrum {
    fn failure(&self) -> std::result::Result<(), fvr_spectrum::SourceError> {
        self.check()
            .map_err(|e| Box::new(e) as fvr_spectrum::SourceError)
    }

    type Row<'a> = SpectrumRow<'a>;
    type Group<'a> = SpectrumGroup<'a>;

    fn meta(&self) -> &SpectrumMeta {
        match &self.body {
            Body::Memory(h) => h.meta(),
            Body::Mapped(s) => s.meta(),
        }
    }

    #[inline]
    fn row(&self, ky: usize, kz: usize) -> SpectrumRow<'_> {
        match &self.body {
            Body::Memory(h) => SpectrumRow::Slice(h.row(ky, kz)),
            Body::Mapped(s) => SpectrumRow::Brick(s.row(ky, kz)),
        }
    }

    #[inline]
    fn contiguous(&self) -> Option<&[Complex32]> {
        match &self.body {
            Body::Memory(h) => h.contiguous(),
            Body::Mapped(_) => None,
        }
    }

    fn group_extent(&self) -> (usize, usize) {
        match &self.body {
            Body::Memory(h) => h.group_extent(),
            Body::Mapped(s) => s.group_extent(),
        }
    }

    fn group(&self, g: usize) -> SpectrumGroup<'_> {
        match &self.body {
            Body::Memory(h) => SpectrumGroup::Slice(h.group(g)),
            Body::Mapped(s) => SpectrumGroup::Brick(s.group(g)),
        }
    }
}

/// Physical extent N_d·s_d of the volume a spectrum was made from (as
/// `fvr_volume::Volume::extent`), for sizing the default image without the volume.
pub fn extent(meta: &SpectrumMeta) -> [f64; 3] {
    std::array::from_fn(|d| meta.dims[d] as f64 * meta.spacing[d])
}

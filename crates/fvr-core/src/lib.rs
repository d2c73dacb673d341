//! The vocabulary every fvr stage shares, with nothing heavy behind it: no scan-format
//! readers, no FFT, no compression, no memory mapping. The math crates (`fvr-sh`,
//! `fvr-spectrum`, `fvr-render`) build on this crate alone; the IO crates sit above it.
//!
//! - [`Volume`]: a dense `f32` grid with its voxel spacing, in the LPS frame of
//!   `formats/geometry.md` (voxel centres centred on the origin).
//! - [`Band`]: what one band of a spectrum is the transform of (density, a spherical-harmonic
//!   volume V_lm, a first moment), and its canonical storage order ([`canonical_bands`]).
//! - [`vec`](crate::vec): 3-vectors.
//! - [`le`]: little-endian field and sample helpers shared by the file formats.
//! - [`atomic`]: the one atomic file writer (hidden unique temporary name, fsync of file and
//!   directory, removal on every error path and on panic).
//! - [`content_hash`]: the one content hash of a volume (the identity of a prepared store).
//! - [`ValueScale`]: the power-of-two scale of voxel values whose transform would overflow
//!   f32.
//! - [`VoxelModel`]: the continuous function the voxel samples stand for (band-limited or
//!   trilinear), whose projection every image is.

pub mod alloc;
pub mod atomic;
mod band;
mod combination;
mod hash;
pub mod le;
pub mod value_scale;
pub mod vec;
mod volume;
mod voxel_model;

pub use alloc::{ensure_fits, physical_memory, try_buffer, try_filled, try_grow, OutOfMemory};
pub use atomic::{
    process_alive, remove_dead_temps, temp_pid, write_atomically, AtomicWriteError, TEMP_MARKER,
};
pub use band::{canonical_bands, sh_band, Band, DEPTH_CUE_BANDS};
pub use combination::{Combination, RANK_TOLERANCE};
pub use hash::{content_hash, ContentHasher, HASH_DOMAIN};
pub use value_scale::ValueScale;
pub use vec::{cross, dot, norm, Vec3};
pub use volume::{InvalidVolume, NonFinite, SampleStats, Volume};
pub use voxel_model::{sinc, VoxelModel};

/// Lowercase hex of bytes (content hashes in names and logs).
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

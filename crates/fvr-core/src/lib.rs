//! The vocabulary every fvr stage shares, with nothing heavy behind it: no scan-format
//! readers, no FFT, no compression, no memory mapping. The math crates (`fvr-sh`,
//! `fvr-spectrum`, `fvr-render`) build on this crate alone; the IO crates sit above it.
//!
//! - [`Volume`]: a dense `f32` grid with its voxel spacing, in the LPS frame of
//!   `formats/geometry.md` (voxel centres centred on the origin).
//! - [`Band`]: what one band of a spectrum is the transform of (density, a spherical-harmonic
//!   volume V_lm, a first moment), and its canonical storage order ([`canonical_bands`]).
//! - [`vec`](mod@vec): 3-vectors.
//! - [`le`]: little-endian field and sample helpers shared by the file formats.
//! - [`atomic`]: the one atomic file writer (hidden unique temporary name, fsync of file and
//!   directory, removal on every error path and on panic).
//! - [`content_hash`]: the one content hash of a volume (the identity of a prepared store).
//! - [`Progress`]: how long steps report their progress to whoever shows it.
//! - [`ValueScale`]: the power-of-two scale of voxel values whose transform would overflow
//!   f32.
//! - [`math`]: `floor` and `round` without libm calls, for the per-sample paths.
//! - [`VoxelModel`]: the continuous function the voxel samples stand for (band-limited or
//!   trilinear), whose projection every image is.

pub mod alloc;
pub mod atomic;
mod band;
mod combination;
mod hash;
pub mod le;
pub mod math;
pub mod progress;
pub mod value_scale;
pub mod vec;
mod volume;
mod voxel_model;

pub use alloc::{ensure_fits, physical_memory, try_buffer, try_filled, try_grow, OutOfMemory};
pub use atomic::{
    abandon_temps, process_alive, remove_dead_temps, temp_pid, write_atomically, AtomicWriteError,
    TEMP_MARKER,
};
pub use band::{canonical_bands, sh_band, Band, DEPTH_CUE_BANDS};
pub use combination::{Combination, RANK_TOLERANCE};
pub use hash::{content_hash, ContentHasher, HASH_DOMAIN};
pub use progress::{NoProgress, Progress};
pub use value_scale::ValueScale;
pub use vec::{cross, dot, norm, Vec3};
pub use volume::{InvalidVolume, NonFinite, SampleStats, SharedSamples, Volume};
pub use voxel_model::{sinc, VoxelModel};

/// Lowercase hex of bytes (content hashes in names and logs).
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// `secs` seconds since 1970-01-01 UTC as ISO 8601, `YYYY-MM-DDThh:mm:ssZ` (the proleptic
/// Gregorian calendar; days from the epoch to a civil date by Hinnant's algorithm).
pub fn utc_iso8601(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod time_tests {
    use super::utc_iso8601;

    #[test]
    fn iso8601_at_the_epoch_leap_days_and_far_ahead() {
        assert_eq!(utc_iso8601(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc_iso8601(1_797_465_600), "2026-12-17T00:00:00Z");
        assert_eq!(utc_iso8601(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc_iso8601(4_107_542_399), "2100-02-28T23:59:59Z");
        assert_eq!(utc_iso8601(4_107_542_400), "2100-03-01T00:00:00Z");
        assert_eq!(utc_iso8601(253_402_300_799), "9999-12-31T23:59:59Z");
    }
}

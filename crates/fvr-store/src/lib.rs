//! Spectra that do not fit in memory: the out-of-core forward transform, and the
//! memory-mapped, brick-compressed spectrum store the slicer reads (`formats/spectrum.md`).
//!
//! * [`prepare`] / [`prepare_input`] / [`prepare_cached`]: a volume → the bands it needs
//!   (density, SH volumes, moments, generated slab by slab by `fvr_sh::bands`) →
//!   the deapodized, padded forward FFT, in core ([`fvr_spectrum::forward_bands`]) or out of
//!   core ([`forward_out_of_core`]: z-slabs, then pencils written straight as bricks, within
//!   a memory budget) → bricks (f32 or f16, optional byte shuffle, optional zstd) → a store
//!   file, written under a temporary name, fsynced and renamed when complete.
//! * [`SpectrumStore`]: opens a store (memory-mapped, or any [`ByteSource`]), checks magic,
//!   versions and checksums, and serves rows through a bounded, thread-safe [`BrickCache`]
//!   (each brick checksummed and decoded once while resident). It implements
//!   [`fvr_spectrum::SpectrumSource`], so `fvr_render::Projector::render` renders it
//!   directly; [`SpectrumStore::load`] decodes a whole store into a
//!   [`fvr_spectrum::HalfSpectrum`], and [`Spectrum::open`] picks one of the two by a memory
//!   budget. A store of several kinds of band (the density and the SH bands of
//!   `--modes xray,contour`) keeps each kind in its own brick set (band groups, format
//!   version 5: [`BandGroups`]); [`SpectrumStore::open_selecting`] and [`Spectrum::open_for`]
//!   read only the groups a request needs.
//! * The cache directory: [`cache_dir`], [`find_in_cache`] (exact or superset match),
//!   [`prepare_cached`], [`list_cache`], [`clear_cache`], [`gc_cache`]. A cached store that
//!   fails its checks is [quarantined](quarantine) (moved to a hidden name) by the lookup
//!   ([`lookup_in_dir`], [`Reuse`]) and prepared again.
//!
//! # The input and the memory budget
//!
//! [`Input::Memory`] is a volume already in memory (any format `fvr` reads): the budget
//! counts the transform's buffers beyond it. [`Input::Fvol`] streams a `.fvol` volume store
//! (`formats/volume.md`) slab by slab from its file (plus the gradient's halo planes), after
//! one sequential checksum pass; then the budget covers the input too, and a 512³ prepare
//! under `--memory 512MiB` peaks at ~500 MiB resident (BENCHMARKS.md). Streaming with reads
//! was chosen over memory-mapping the input because mapped pages count as resident and stay
//! so as long as the mapping lives; reads into a slab buffer keep the bound.
//!
//! # Preparing and opening a store
//!
//! ```no_run
//! # fn demo(vol: &fvr_core::Volume) -> Result<(), fvr_store::StoreError> {
//! let opts = fvr_store::PrepareOptions::default(); // X-ray band, pad 2, es:7, f32
//! // Reuse a cached store that serves the request (exact or superset), or build one.
//! let cached = fvr_store::prepare_cached(vol, &opts)?;
//! // In memory if it fits the budget, else mapped and read through a brick cache.
//! let spec = fvr_store::Spectrum::open(&cached.path, opts.memory)?;
//! # let _ = spec; Ok(()) }
//! ```
//!
//! Rendering (modes, views, batches, images with their metadata) is the `fvr` crate's
//! library entry point; the projector reads a store through
//! [`fvr_spectrum::SpectrumSource`], whose `failure` reports a corrupt brick so a render
//! returns that error instead of an image.

mod brick;
mod bytes;
mod cache;
mod cachedir;
mod dist;
mod error;
mod format;
mod ooc;
mod prepare;
mod reader;
mod source;
mod spectrum;
mod writer;

pub use brick::{
    band_values, decode_brick, encode_brick, encode_tile, shuffle, unshuffle, BandGroups,
    BrickGrid, EncodedBrick, Encoding,
};
pub use cache::{BrickCache, BrickData, CacheStats};
pub use cachedir::{
    cache_dir, clear_cache, find_in_cache, find_in_dir, gc_cache, gc_cache_with, list_cache,
    lookup_in_dir, prepare_cached, prepare_cached_in, prepare_in_cache, quarantine,
    remove_idle_locks, set_lock_wait_hook, store_file_name, CacheEntry, CacheRequest, CachedStore,
    GcPolicy, GcReason, GcReport, LockWait, LockWaitHook, Lookup, Quarantined, Removed, Reuse,
    DEFAULT_GC_MAX_BYTES, DEFAULT_GC_MAX_UNUSED, LOCK_PREFIX, QUARANTINE_PREFIX, STALE_TEMP_AGE,
    STORE_EXT,
};
pub use dist::{
    prepare_distributed, thread_communicators, Communicator, DistPlan, DistReport, PhaseSeconds,
    ThreadCommunicator,
};
pub use error::{Result, StoreError};
pub use format::{
    band_groups, BandSpec, Codec, Footer, IndexEntry, KernelSpec, Manifest, Precision, BRICK_ALIGN,
    FOOTER_LEN, FORMAT_VERSION, HEADER_LEN, INDEX_ENTRY_LEN, MAGIC,
};
pub use ooc::{forward_out_of_core, OocPlan, OocStats};
pub use prepare::{
    canonical_bands, choose_transform, default_memory, format_size, hex, in_core_bytes,
    manifest_for, parse_size, prepare, prepare_input, prepare_into, prepare_with_hash, value_scale,
    Built, Input, PrepareOptions, PrepareReport, Transform, DEFAULT_BRICK, DEFAULT_ZSTD_LEVEL,
};
pub use reader::{read_manifest, RowRef, SpectrumStore, DEFAULT_CACHE_BYTES};
pub use source::{ByteSource, MemSource, MmapSource};
pub use spectrum::{extent, Load, Spectrum, SpectrumGroup, SpectrumRow};
pub use writer::{
    brick_values, encoding_of, temp_name, write_atomically, write_spectrum, StoreWriter,
    TEMP_MARKER,
};

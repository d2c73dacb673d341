//! fvr: Fourier volume rendering with contour extraction — the library entry point.
//!
//! This crate holds the policy between the stages, so that the `fvr` command line, a Python
//! binding or any Rust program get the same behaviour from the same calls:
//!
//! 1. [`open`] an input: any volume format (NRRD, NIfTI-1, MetaImage, DICOM series, raw via
//!    `fvr_volume`), a `.fvol` volume store (streamed) or a `.fvrs` spectrum store.
//! 2. Say what a pixel measures: a [`ModeRequest`] (X-ray, contour, shaded; degree of the
//!    series by `lmax` or `tolerance`; light; depth cue; gradient), [resolved](ModeRequest::resolve)
//!    once into a [`ResolvedMode`] that gives the [`RenderMode`] of each view.
//! 3. [`Spectra::obtain`] the bands that mode reads: reuse a cached store that serves them,
//!    prepare one (within a memory budget, out of core when needed), open the store given
//!    (refused when it cannot honour the request), or transform in memory for one use
//!    ([`Cache::Off`]). A cached store that fails its checks is quarantined and prepared
//!    again, also when a render meets the damage ([`Spectra::render_healing`]).
//! 4. [`render_views`]: single views, turntables ([`turntable`]), view lists; batches of one
//!    pass over a store read through its brick cache. Each [`Frame`] carries its header
//!    ([`FrameAttributes`], the one EXR attribute set of `formats/exr.md`) and
//!    [writes](Frame::write) itself atomically.
//!
//! Errors are typed ([`Error`]): a corrupt store brick is [`Error::Store`] naming the file
//! and the brick, returned instead of an image.
//!
//! # Example: a contour image of a phantom, to an EXR
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use fvr::{Cache, ModeKind, ModeRequest, Spectra, SpectraOptions, ViewBasis};
//!
//! let volume = fvr_phantom::shepp_logan([40; 3], [1.0; 3])?;
//! let input = fvr::Input::from_volume(volume);
//! // Contours of sin^16 θ, L chosen by the default tolerance (L = 4: 15 spectra).
//! let mode = ModeRequest::new(ModeKind::Contour).resolve()?;
//! let options = SpectraOptions {
//!     cache: Cache::Off, // in memory, for this render only
//!     ..Default::default()
//! };
//! let spectra = Spectra::obtain(&input, &mode.bands(), &options)?;
//! let view = ViewBasis::new([0.0, 1.0, 0.0], Some([0.0, 0.0, 1.0]))?; // anterior–posterior
//! let grid = spectra.grid(None, None)?;
//! let out = std::env::temp_dir().join(format!("fvr-doc-{}.exr", std::process::id()));
//! fvr::render_views(&spectra, &mode, &[view], &grid, fvr::DEFAULT_BATCH_MEMORY, false, |f| {
//!     assert_eq!(f.attributes.mode.name(), "contour");
//!     f.write(&out, None, &mut fvr::SequencePreview::default(), fvr::Compression::Zip)?;
//!     Ok(true)
//! })?;
//! assert!(out.exists());
//! # std::fs::remove_file(&out)?;
//! # Ok(()) }
//! ```

mod attributes;
mod degree;
mod error;
mod input;
mod mode;
mod ops;
mod quality;
mod reference;
mod render;
mod sequence;
mod spectra;
mod values;

pub use attributes::{layered_name, FrameAttributes, Method, Provenance};
pub use degree::{
    check_k, check_pad, transfer_name, Degree, DegreeChoice, DegreeRequest,
    DEFAULT_CONTOUR_TOLERANCE, DEFAULT_K, DEFAULT_PAD, DEFAULT_SHADED_LMAX, MAX_K, MAX_RENDER_LMAX,
};
pub use error::{Error, Result};
pub use fvr_render::peak::{measure_peak, view_flops, MachinePeak};
pub use input::{is_spectrum_store, open, open_with, Input, OpenOptions};
pub use mode::{
    bands_of, refuse_unread, refuse_unread_as, ModeKind, ModeParam, ModeParams, ModeRequest,
    ParamStyle, ResolvedMode, DEFAULT_VOXEL_MODEL,
};
pub use ops::{Crop, VolumeOps, HU_PROVENANCE};
pub use quality::{
    f16_setting_of, fastest_within, min_error, setting_of, AccuracyChoice, AccuracyRequest,
    Quality, Setting, COST_TIE, MAX_INTEGRAL_ERROR, SETTINGS,
};
pub use reference::{mode_field, reference_view};
pub use render::{
    batch_size, frame_path, nonzero_rect, render_layered, render_layered_part, render_views,
    write_frames, DataWindow, ExrOptions, Frame, RenderStats, COVERAGE_SAMPLES,
    DEFAULT_BATCH_MEMORY,
};
pub use sequence::{FramePattern, Sequence, DEFAULT_FRAME_DIGITS, MAX_FRAME};
pub use spectra::{
    combination_for, combination_for_modes, combination_note, combination_to_prepare, image_grid,
    prepare, prepare_distributed, Cache, Origin, Prepared, Spectra, SpectraOptions, StoreTarget,
    LAZY_VIEWS, LAZY_VIEWS_BANDS, VIEW_TOLERANCE,
};
pub use values::{
    CtEvidence, HuMode, ValueFacts, ValueOptions, ValuePlan, HU_AIR, HU_AIR_RANGE, HU_INTERCEPT,
    HU_MIN_MAXIMUM,
};

pub use fvr_core::{Band, Combination, NoProgress, Progress, Vec3, Volume, VoxelModel};
pub use fvr_exr::{Compression, Image, PreviewOptions, PreviewWindow, SequencePreview};
pub use fvr_geometry::{parse_views, turntable, ImageGrid, ImageSize, NamedView, ViewBasis};
pub use fvr_render::RenderMode;
pub use fvr_sh::{GradientOperator, ShWindow};
pub use fvr_spectrum::{Deapodization, KernelChoice, DEFAULT_KERNEL};
pub use fvr_store::Quarantined;
/// Runs a closure with a progress receiver for the reads and prepares inside it (see
/// [`fvr_volume::progress`]).
pub use fvr_volume::with_progress;

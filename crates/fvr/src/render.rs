//! Rendering views from [`Spectra`]: single views, turntables and view lists, in batches of
//! one pass over a store when it is read through its brick cache.

use crate::attributes::{FrameAttributes, Method};
use crate::error::Result;
use crate::mode::ResolvedMode;
use crate::spectra::Spectra;
use fvr_exr::{Compression, Image, SequencePreview};
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_render::Projector;
use std::path::{Path, PathBuf};

/// Default memory for the planned slice samples of one batch (about
/// [`fvr_render::BATCH_BYTES_PER_SAMPLE`] bytes per sample, at most ~24 MB per 445×445 view).
pub const DEFAULT_BATCH_MEMORY: u64 = 512 << 20;

/// One rendered view with its header.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Position in the sequence.
    pub index: usize,
    pub image: Image,
    pub attributes: FrameAttributes,
    /// Seconds sampling the slice and in the inverse FFT.
    pub slice_seconds: f64,
    pub ifft_seconds: f64,
}

impl Frame {
    /// Writes the EXR (atomically) and, if asked, a tone-mapped PNG preview windowed by the
    /// sequence's `preview` (one window for every frame by default).
    pub fn write(
        &self,
        exr: &Path,
        png: Option<&Path>,
        preview: &mut SequencePreview,
        compression: Compression,
    ) -> Result<()> {
        fvr_exr::write_exr(exr, &self.image, &self.attributes.to_exr(), compression)?;
        if let Some(png) = png {
            preview.write(png, &self.image)?;
        }
        Ok(())
    }
}

/// Refuses an image holding a NaN or ±Inf pixel (never a silent NaN): readers refuse non-finite
/// voxels and a transform that would overflow f32 is scaled ([`fvr_core::ValueScale`]), so
/// one here means an image whose own values exceed f32 (line integrals of values near f32's
/// limit), or damage a checksum missed.
pub fn check_finite(what: &str, image: &Image) -> Result<()> {
    let Some(first) = image.data.iter().position(|v| !v.is_finite()) else {
        return Ok(());
    };
    let count = image.data.iter().filter(|v| !v.is_finite()).count();
    Err(crate::error::invalid(format!(
        "{what}: {count} of the image's {} pixels are NaN or ±Inf (the first, at column {}, \
         row {}, is {}); nothing written. The image's values exceed f32's range (±3.4e38, \
         that of EXR float pixels): scale the volume's values down",
        image.data.len(),
        first % image.width.max(1),
        first / image.width.max(1),
        image.data[first]
    )))
}

/// What a render did.
#[derive(Clone, Debug, Default)]
pub struct RenderStats {
    pub views: usize,
    /// Views per batch (1: one view at a time).
    pub batch: usize,
    pub slice_seconds: f64,
    pub ifft_seconds: f64,
}

/// `OUT.exr` → `OUT.0007.exr` (the numbering compositing tools expect for sequences): frame
/// `frame` of a plain name ([`crate::FramePattern`] also reads `OUT.####.exr` and `%04d`).
pub fn frame_path(path: &Path, frame: usize) -> PathBuf {
    crate::sequence::FramePattern::plain(path).path(frame as u64)
}

/// Views per batch: a store read through its brick cache renders in batches each in one
/// pass over the store (every brick decoded once per batch), each batch holding its planned
/// slice samples in at most `batch_memory` bytes; spectra in memory render view by view.
pub fn batch_size(
    spectra: &Spectra,
    first: &ViewBasis,
    grid: &ImageGrid,
    batch_memory: u64,
) -> usize {
    if spectra.all_in_memory() {
        return 1;
    }
    let per_view =
        spectra.source().samples_per_view(first, grid) * fvr_render::BATCH_BYTES_PER_SAMPLE;
    usize::try_from(batch_memory / per_view.max(1) as u64)
        .unwrap_or(usize::MAX)
        .max(1)
}

/// Renders `views` of `mode` on `grid`, handing each finished [`Frame`] to `sink` in order
/// (a sink returning `Ok(false)` stops the render). `sequence` numbers the frames
/// (`fvrFrame`, `fvrFrameCount`) even for a single view.
///
/// Refuses a mode the spectra cannot serve; a corrupt store brick is an error, never an
/// image.
pub fn render_views(
    spectra: &Spectra,
    mode: &ResolvedMode,
    views: &[ViewBasis],
    grid: &ImageGrid,
    batch_memory: u64,
    sequence: bool,
    mut sink: impl FnMut(Frame) -> Result<bool>,
) -> Result<RenderStats> {
    let Some(first) = views.first() else {
        return Ok(RenderStats::default());
    };
    spectra.check_serves(&mode.for_view(first), first)?;
    let meta = spectra.meta();
    let voxel_model = mode.request.voxel_model;
    let method = |period| Method::Fourier {
        pad: meta.pad,
        interp: meta.kernel.family().to_string(),
        deapodization: meta.deapodization,
        voxel_model,
        period,
    };
    let per_batch = batch_size(spectra, first, grid, batch_memory);
    let projector = Projector::with_voxel_model(voxel_model);
    let count = views.len();
    let mut stats = RenderStats {
        views: count,
        batch: per_batch,
        ..Default::default()
    };
    for (c, chunk) in views.chunks(per_batch).enumerate() {
        let modes: Vec<_> = chunk.iter().map(|b| mode.for_view(b)).collect();
        let mut requests = Vec::with_capacity(chunk.len());
        for (basis, m) in chunk.iter().zip(&modes) {
            let w = spectra.weights(m, basis).ok_or_else(|| {
                crate::error::invalid(format!(
                    "the spectra cannot serve {} mode for the view {:?}",
                    m.name(),
                    basis.forward
                ))
            })?;
            requests.push((w, *basis));
        }
        let images = spectra.source().render_batch(&projector, &requests, grid)?;
        for (j, ((basis, m), img)) in chunk.iter().zip(modes).zip(images).enumerate() {
            let index = c * per_batch + j;
            stats.slice_seconds += img.slice_seconds;
            stats.ifft_seconds += img.ifft_seconds;
            let frame = Frame {
                index,
                attributes: FrameAttributes {
                    basis: *basis,
                    pixel: grid.pixel,
                    mode: m,
                    // What the SH bands were made with (a store's own), not what was asked.
                    gradient: spectra.gradient().unwrap_or(mode.request.gradient),
                    method: method(img.period),
                    frame: sequence.then_some((index, count)),
                },
                image: Image {
                    width: img.width,
                    height: img.height,
                    data: img.data,
                },
                slice_seconds: img.slice_seconds,
                ifft_seconds: img.ifft_seconds,
            };
            check_finite(&format!("view {index}"), &frame.image)?;
            if !sink(frame)? {
                return Ok(stats);
            }
        }
    }
    Ok(stats)
}

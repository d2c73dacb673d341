//! Rendering views from [`Spectra`]: single views, turntables and view lists, in batches of
//! one pass over a store when it is read through its brick cache.

use crate::attributes::{FrameAttributes, Method, Provenance};
use crate::error::Result;
use crate::mode::ResolvedMode;
use crate::spectra::Spectra;
use fvr_core::VoxelModel;
use fvr_exr::{Compression, Image, SequencePreview};
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_render::Projector;
use std::path::{Path, PathBuf};

/// Default memory for what one batch plans ([`Projector::batch_bytes_per_view`]: about
/// [`fvr_render::BATCH_BYTES_PER_SAMPLE`] bytes per slice sample, at most ~24 MB per 445×445
/// view; a multi-band view's slab ~21 MB at 512² stored rows).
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
    /// Of `slice_seconds`, planning and combining the bands over the slab (see
    /// `fvr_render::Rendered::slab_seconds`).
    pub slab_seconds: [f64; 2],
    /// Grid points the slab combined (`fvr_render::Rendered::slab_points`).
    pub slab_points: usize,
}

impl Frame {
    /// Writes the EXR (atomically, with the camera attributes) and, if asked, a tone-mapped
    /// PNG preview windowed by the sequence's `preview` (one window for every frame by
    /// default).
    pub fn write(
        &self,
        exr: &Path,
        png: Option<&Path>,
        preview: &mut SequencePreview,
        compression: Compression,
    ) -> Result<()> {
        let opts = ExrOptions {
            compression,
            ..Default::default()
        };
        write_frames(std::slice::from_ref(self), exr, png, preview, &opts)
    }
}

/// What pixels of an image an EXR stores.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DataWindow {
    /// Every pixel.
    #[default]
    Full,
    /// The bounding box of the volume's shadow (the pixels whose coverage is above zero); the
    /// display window stays the whole image.
    Shadow,
}

impl std::str::FromStr for DataWindow {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "full" => Ok(DataWindow::Full),
            "shadow" => Ok(DataWindow::Shadow),
            _ => Err(format!("expected full or shadow, got {s:?}")),
        }
    }
}

/// Subsamples per pixel side of the coverage alpha (16 rays per pixel).
pub const COVERAGE_SAMPLES: usize = 4;

/// How frames become an EXR file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExrOptions {
    pub compression: Compression,
    /// A coverage alpha channel `A`: per pixel, the fraction of 4×4 rays through it that meet
    /// the volume's box (its shadow).
    pub alpha: bool,
    pub data_window: DataWindow,
    /// Stated in every file's header.
    pub provenance: Provenance,
}

/// The bounding box of the pixels whose value is above zero (None: no such pixel).
pub fn nonzero_rect(image: &Image) -> Option<fvr_exr::PixelRect> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, v) in image.data.iter().enumerate() {
        if *v > 0.0 {
            let (x, y) = (i % image.width, i / image.width);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
    }
    (x0 != usize::MAX).then(|| fvr_exr::PixelRect {
        x: x0,
        y: y0,
        width: x1 - x0 + 1,
        height: y1 - y0 + 1,
    })
}

/// Writes the frames of one view as one EXR: a single frame as the plain channel `Y`,
/// several (one per mode) as the layers `MODE.Y` of one part, with the standard camera
/// attributes, the coverage alpha and data window `opts` asks for, and the provenance; then,
/// if asked, a PNG preview of the first frame. `formats/exr.md` specifies the file.
///
/// Refuses frames that do not share one view (or repeat a mode).
pub fn write_frames(
    frames: &[Frame],
    exr: &Path,
    png: Option<&Path>,
    preview: &mut SequencePreview,
    opts: &ExrOptions,
) -> Result<()> {
    let Some(first) = frames.first() else {
        return Err(crate::error::invalid("no frame to write"));
    };
    let layers: Vec<FrameAttributes> = frames.iter().map(|f| f.attributes.clone()).collect();
    let mut attrs = if frames.len() == 1 {
        first.attributes.to_exr()
    } else {
        FrameAttributes::layered_exr(&layers).ok_or_else(|| {
            crate::error::invalid(format!(
                "{}: the layers of one file must be distinct modes of one view",
                exr.display()
            ))
        })?
    };
    attrs.extend(opts.provenance.to_exr());
    let a = &first.attributes;
    let grid = ImageGrid {
        width: first.image.width,
        height: first.image.height,
        pixel: a.pixel,
    };
    let half = a.extent.map(|e| e / 2.0);
    let (cam, ndc) = grid.camera_matrices(&a.basis, fvr_core::norm(half));
    let camera = fvr_exr::CameraMatrices {
        world_to_camera: cam.map(|v| v as f32),
        world_to_ndc: ndc.map(|v| v as f32),
    };
    let coverage = (opts.alpha || opts.data_window == DataWindow::Shadow).then(|| Image {
        width: grid.width,
        height: grid.height,
        data: grid.box_coverage(&a.basis, half, COVERAGE_SAMPLES),
    });
    let data_window = match (&coverage, opts.data_window) {
        // A view that misses the volume keeps one pixel: an EXR data window is never empty.
        (Some(c), DataWindow::Shadow) => Some(nonzero_rect(c).unwrap_or(fvr_exr::PixelRect {
            x: 0,
            y: 0,
            width: 1,
            height: 1,
        })),
        _ => None,
    };
    let named: Vec<(&str, &Image)> = frames
        .iter()
        .map(|f| {
            let name = if frames.len() == 1 {
                ""
            } else {
                f.attributes.mode.name()
            };
            (name, &f.image)
        })
        .collect();
    let frame = fvr_exr::ExrFrame {
        layers: &named,
        alpha: coverage.as_ref().filter(|_| opts.alpha),
        data_window,
        camera: Some(camera),
        attrs: &attrs,
    };
    fvr_exr::write_exr_frame(exr, &frame, opts.compression)?;
    if let Some(png) = png {
        preview.write(png, &first.image)?;
    }
    Ok(())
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
/// pass over the store (every brick decoded once per batch), each batch holding what it
/// plans (slice samples, or the views' slabs: [`Projector::batch_bytes_per_view`]) in at most
/// `batch_memory` bytes; spectra in memory render view by view. The bytes per view are the
/// largest of up to `BATCH_SIZE_PROBES` views spread over `views` (a turntable's views need
/// about the same; other lists may vary more), with a quarter more for the views not planned.
pub fn batch_size(
    spectra: &Spectra,
    views: &[ViewBasis],
    voxel_model: VoxelModel,
    grid: &ImageGrid,
    batch_memory: u64,
) -> usize {
    if spectra.all_in_memory() || views.is_empty() {
        return 1;
    }
    let projector = Projector::with_voxel_model(voxel_model);
    let step = views.len().div_ceil(BATCH_SIZE_PROBES);
    let largest = views
        .iter()
        .step_by(step)
        .map(|v| spectra.source().batch_bytes_per_view(&projector, v, grid))
        .max()
        .unwrap_or(0);
    let per_view = largest.saturating_add(largest / 4).max(1);
    usize::try_from(batch_memory / per_view as u64)
        .unwrap_or(usize::MAX)
        .max(1)
}

/// Views [`batch_size`] plans to size a batch.
pub const BATCH_SIZE_PROBES: usize = 8;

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
    let modes = std::slice::from_ref(mode);
    render_layered(
        spectra,
        modes,
        views,
        grid,
        batch_memory,
        sequence,
        |mut f| sink(f.remove(0)),
    )
}

/// Renders every mode of `modes` for each of `views` in the same passes over the store (the
/// views of a batch and all their modes read each brick once), handing the frames of each
/// view (one per mode, in the order of `modes`) to `sink` in view order; otherwise as
/// [`render_views`]. The batch memory is shared by the modes.
pub fn render_layered(
    spectra: &Spectra,
    modes: &[ResolvedMode],
    views: &[ViewBasis],
    grid: &ImageGrid,
    batch_memory: u64,
    sequence: bool,
    sink: impl FnMut(Vec<Frame>) -> Result<bool>,
) -> Result<RenderStats> {
    let all = 0..views.len();
    render_layered_part(
        spectra,
        modes,
        views,
        all,
        grid,
        batch_memory,
        sequence,
        sink,
    )
}

/// [`render_layered`] of the views `part` of the sequence `views` only (one process's share
/// of a sequence rendered by several): each frame keeps its index and count in the whole
/// sequence, and its pixels are those of the whole sequence's render (every view is
/// rendered on its own, whatever the batches).
#[allow(clippy::too_many_arguments)]
pub fn render_layered_part(
    spectra: &Spectra,
    modes: &[ResolvedMode],
    views: &[ViewBasis],
    part: std::ops::Range<usize>,
    grid: &ImageGrid,
    batch_memory: u64,
    sequence: bool,
    mut sink: impl FnMut(Vec<Frame>) -> Result<bool>,
) -> Result<RenderStats> {
    render_parts(
        spectra,
        modes,
        views,
        part,
        grid,
        batch_memory,
        sequence,
        &mut sink,
    )
}

/// [`render_layered_part`] with the sink behind a reference: not generic, so the projector's
/// code for both kinds of source is compiled once, here, and not again in every program (and
/// test) that renders through this crate with a closure of its own.
#[allow(clippy::too_many_arguments)]
fn render_parts(
    spectra: &Spectra,
    modes: &[ResolvedMode],
    views: &[ViewBasis],
    part: std::ops::Range<usize>,
    grid: &ImageGrid,
    batch_memory: u64,
    sequence: bool,
    sink: &mut dyn FnMut(Vec<Frame>) -> Result<bool>,
) -> Result<RenderStats> {
    let count = views.len();
    let Some(mine) = views.get(part.clone()) else {
        return Err(crate::error::invalid(format!(
            "views {part:?} of a sequence of {count}"
        )));
    };
    let (false, Some(mode)) = (mine.is_empty(), modes.first()) else {
        return Ok(RenderStats::default());
    };
    spectra.check_serves_all(modes, mine)?;
    let meta = spectra.meta();
    let voxel_model = mode.request.voxel_model;
    if modes.iter().any(|m| m.request.voxel_model != voxel_model) {
        return Err(crate::error::invalid(
            "the modes of one render share one voxel model",
        ));
    }
    let method = |period| Method::Fourier {
        pad: meta.pad,
        interp: meta.kernel.family().to_string(),
        deapodization: meta.deapodization,
        voxel_model,
        period,
    };
    let extent: [f64; 3] = std::array::from_fn(|d| meta.dims[d] as f64 * meta.spacing[d]);
    let per_batch =
        (batch_size(spectra, mine, voxel_model, grid, batch_memory) / modes.len()).max(1);
    let projector = Projector::with_voxel_model(voxel_model);
    let mut stats = RenderStats {
        views: mine.len(),
        batch: per_batch,
        ..Default::default()
    };
    for (c, chunk) in mine.chunks(per_batch).enumerate() {
        let mut requests = Vec::with_capacity(chunk.len() * modes.len());
        let mut render_modes = Vec::with_capacity(requests.capacity());
        for basis in chunk {
            for mode in modes {
                let m = mode.for_view(basis);
                let w = spectra.weights(&m, basis).ok_or_else(|| {
                    crate::error::invalid(format!(
                        "the spectra cannot serve {} mode for the view {:?}",
                        m.name(),
                        basis.forward
                    ))
                })?;
                requests.push((w, *basis));
                render_modes.push((m, mode.request.gradient));
            }
        }
        let mut images = spectra
            .source()
            .render_batch(&projector, &requests, grid)?
            .into_iter();
        let mut render_modes = render_modes.into_iter();
        for (j, basis) in chunk.iter().enumerate() {
            let index = part.start + c * per_batch + j;
            let mut frames = Vec::with_capacity(modes.len());
            for _ in modes {
                let (img, (m, gradient)) = images
                    .next()
                    .zip(render_modes.next())
                    .ok_or_else(|| crate::error::invalid("a batch returned too few images"))?;
                stats.slice_seconds += img.slice_seconds;
                stats.ifft_seconds += img.ifft_seconds;
                let frame = Frame {
                    index,
                    attributes: FrameAttributes {
                        basis: *basis,
                        pixel: grid.pixel,
                        mode: m,
                        // What the SH bands were made with (a store's own), not what was asked.
                        gradient: spectra.gradient().unwrap_or(gradient),
                        method: method(img.period),
                        frame: sequence.then_some((index, count)),
                        extent,
                    },
                    image: Image {
                        width: img.width,
                        height: img.height,
                        data: img.data,
                    },
                    slice_seconds: img.slice_seconds,
                    ifft_seconds: img.ifft_seconds,
                    slab_seconds: img.slab_seconds,
                    slab_points: img.slab_points,
                };
                check_finite(&format!("view {index}"), &frame.image)?;
                frames.push(frame);
            }
            if !sink(frames)? {
                return Ok(stats);
            }
        }
    }
    Ok(stats)
}

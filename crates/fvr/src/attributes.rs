//! The EXR header of every image fvr writes: one typed struct, turned into attributes in one
//! place ([`FrameAttributes::to_exr`]). `formats/exr.md` specifies each attribute.

use fvr_core::VoxelModel;
use fvr_exr::AttrValue;
use fvr_geometry::{Vec3, ViewBasis};
use fvr_render::RenderMode;
use fvr_sh::GradientOperator;
use fvr_spectrum::Deapodization;

/// How an image was computed.
#[derive(Clone, Debug, PartialEq)]
pub enum Method {
    /// From spectra: the pad factor and the interpolation kernel family they were made for,
    /// the voxel model whose projection the image is, and the image's period in pixels
    /// ([`fvr_render::Rendered::period`]).
    Fourier {
        pad: f64,
        interp: String,
        /// How the spectra were deapodized (a version-1 store: continuous).
        deapodization: Deapodization,
        voxel_model: VoxelModel,
        period: [usize; 2],
    },
    /// By ray marching (`exact`: the untruncated transfer function), `step` in voxels.
    Reference { exact: bool, step: f64 },
}

/// Everything an image's header states.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameAttributes {
    /// The view.
    pub basis: ViewBasis,
    /// Pixel side in world units.
    pub pixel: f64,
    /// The mode, with its parameters (k, L, light, depth cue).
    pub mode: RenderMode,
    /// The gradient operator of the SH bands (contour and shaded modes).
    pub gradient: GradientOperator,
    pub method: Method,
    /// (frame index, frame count) of an image sequence.
    pub frame: Option<(usize, usize)>,
    /// The volume's box, Nd·sd world units per axis, centred on the world origin
    /// (`formats/geometry.md`): where the camera attributes place the volume.
    pub extent: Vec3,
}

/// What an image came from, stated in its header (`formats/exr.md`, "Provenance").
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Provenance {
    /// The input as the user named it (`fvrInput`).
    pub input: Option<String>,
    /// The spectrum store the image was rendered from (`fvrStore`).
    pub store: Option<String>,
    /// BLAKE3 of the volume's samples, hex (`fvrContentHash`), as a store records it.
    pub content_hash: Option<String>,
    /// For a store shaped by its views: how many combined bands it holds, and of how many
    /// of the mode's bands (`fvrCombinedBands`).
    pub combined_bands: Option<(usize, usize)>,
    /// The operations applied to the volume's values before its spectra were made (window,
    /// rescale, a Hounsfield-unit conversion), one line each (`fvrValueOps`, joined by `; `).
    pub value_ops: Vec<String>,
}

impl Provenance {
    /// The attributes, those known only.
    pub fn to_exr(&self) -> Vec<(String, AttrValue)> {
        let mut a = Vec::new();
        let text = |v: &str| AttrValue::Text(v.to_string());
        if let Some(i) = &self.input {
            a.push(("fvrInput".to_string(), text(i)));
        }
        if let Some(s) = &self.store {
            a.push(("fvrStore".to_string(), text(s)));
        }
        if let Some(h) = &self.content_hash {
            a.push(("fvrContentHash".to_string(), text(h)));
        }
        if let Some((rank, of)) = self.combined_bands {
            let int = |v: usize| i32::try_from(v).unwrap_or(i32::MAX);
            a.push((
                "fvrCombinedBands".to_string(),
                AttrValue::V2I([int(rank), int(of)]),
            ));
        }
        if !self.value_ops.is_empty() {
            a.push(("fvrValueOps".to_string(), text(&self.value_ops.join("; "))));
        }
        a
    }
}

/// The attribute name of a per-mode attribute in a layered file: the layer's name after
/// `fvr`, capitalised (`fvrK` of layer `contour` is `fvrContourK`).
pub fn layered_name(layer: &str, name: &str) -> String {
    let rest = name.strip_prefix("fvr").unwrap_or(name);
    let mut out = String::from("fvr");
    for part in layer.split(['-', '_']) {
        let mut c = part.chars();
        if let Some(first) = c.next() {
            out.extend(first.to_uppercase());
            out.push_str(c.as_str());
        }
    }
    out.push_str(rest);
    out
}

/// A vector attribute; −0 is written as 0 (a headlight's light of `--dir 0,1,0` is 0,−1,0,
/// not −0,−1,−0).
fn v3(a: Vec3) -> AttrValue {
    AttrValue::V3F(a.map(|x| x as f32 + 0.0))
}

impl FrameAttributes {
    /// The attributes of a file holding this one image (the writer sorts them by name).
    pub fn to_exr(&self) -> Vec<(String, AttrValue)> {
        let mut a = self.common();
        a.push(("fvrMode", AttrValue::Text(self.mode.name().into())));
        a.extend(self.mode_attributes());
        a.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }

    /// The attributes of a layered file holding `layers` (one view, one frame per mode): the
    /// view, method and sequence of the first (all must share them), `fvrMode` listing the
    /// layers' modes in order, and each layer's mode attributes under [`layered_name`].
    /// None when the layers do not share the view, the grid, the method and the sequence, or
    /// repeat a mode.
    pub fn layered_exr(layers: &[FrameAttributes]) -> Option<Vec<(String, AttrValue)>> {
        let first = layers.first()?;
        let mut names: Vec<&str> = Vec::with_capacity(layers.len());
        for l in layers {
            let shared = l.basis == first.basis
                && l.pixel == first.pixel
                && l.method == first.method
                && l.frame == first.frame
                && l.extent == first.extent;
            if !shared || names.contains(&l.mode.name()) {
                return None;
            }
            names.push(l.mode.name());
        }
        let mut a: Vec<(String, AttrValue)> = first
            .common()
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
        a.push(("fvrMode".into(), AttrValue::Text(names.join(","))));
        for l in layers {
            for (k, v) in l.mode_attributes() {
                a.push((layered_name(l.mode.name(), k), v));
            }
        }
        Some(a)
    }

    /// What depends on the mode (its parameters), without `fvrMode`.
    fn mode_attributes(&self) -> Vec<(&'static str, AttrValue)> {
        let mut a = Vec::new();
        let gradient = || AttrValue::Text(self.gradient.to_string());
        match &self.mode {
            RenderMode::Xray => {}
            RenderMode::DepthCued { a: ca, b: cb } => {
                a.push(("fvrDepthCue", AttrValue::V2F([*ca as f32, *cb as f32])));
            }
            RenderMode::Contour { k, lmax, window } => {
                a.push(("fvrK", AttrValue::I32(*k as i32)));
                a.push(("fvrLmax", AttrValue::I32(*lmax as i32)));
                a.push(("fvrShWindow", AttrValue::Text(window.name().into())));
                a.push(("fvrGradient", gradient()));
            }
            RenderMode::Shaded {
                light,
                lmax,
                window,
            } => {
                a.push(("fvrLight", v3(*light)));
                a.push(("fvrLmax", AttrValue::I32(*lmax as i32)));
                a.push(("fvrShWindow", AttrValue::Text(window.name().into())));
                a.push(("fvrGradient", gradient()));
            }
        }
        a
    }

    /// What every layer of a view shares: the view, the method, the sequence, the volume.
    fn common(&self) -> Vec<(&'static str, AttrValue)> {
        let b = &self.basis;
        let mut a: Vec<(&str, AttrValue)> = vec![
            ("fvrDir", v3(b.forward)),
            ("fvrUp", v3(b.up_hint)),
            ("fvrRight", v3(b.right)),
            ("fvrImageUp", v3(b.up)),
            ("fvrPixelSize", AttrValue::F64(self.pixel)),
            (
                "fvrVersion",
                AttrValue::Text(env!("CARGO_PKG_VERSION").into()),
            ),
        ];
        match &self.method {
            Method::Fourier {
                pad,
                interp,
                deapodization,
                voxel_model,
                period,
            } => {
                a.push(("fvrPad", AttrValue::F64(*pad)));
                a.push(("fvrInterp", AttrValue::Text(interp.clone())));
                let d = deapodization.name().into();
                a.push(("fvrDeapodization", AttrValue::Text(d)));
                a.push(("fvrMethod", AttrValue::Text("fourier".into())));
                a.push(("fvrVoxelModel", AttrValue::Text(voxel_model.name().into())));
                let [mx, my] = period.map(|m| i32::try_from(m).unwrap_or(i32::MAX));
                a.push(("fvrImagePeriod", AttrValue::V2I([mx, my])));
            }
            Method::Reference { exact, step } => {
                let m = if *exact {
                    "reference-exact"
                } else {
                    "reference"
                };
                a.push(("fvrMethod", AttrValue::Text(m.into())));
                a.push(("fvrStep", AttrValue::F64(*step)));
                // A trilinear ray march integrates the linear model, always.
                let linear = VoxelModel::Linear.name();
                a.push(("fvrVoxelModel", AttrValue::Text(linear.into())));
            }
        }
        if let Some((i, n)) = self.frame {
            a.push(("fvrFrame", AttrValue::I32(i as i32)));
            a.push(("fvrFrameCount", AttrValue::I32(n as i32)));
        }
        a.push(("fvrVolumeExtent", v3(self.extent)));
        a
    }
}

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
}

fn v3(a: Vec3) -> AttrValue {
    AttrValue::V3F([a[0] as f32, a[1] as f32, a[2] as f32])
}

impl FrameAttributes {
    /// The attributes, in the order they are written.
    pub fn to_exr(&self) -> Vec<(String, AttrValue)> {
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
            ("fvrMode", AttrValue::Text(self.mode.name().into())),
        ];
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
        a.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }
}

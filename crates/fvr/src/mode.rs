//! What the user asks a pixel to measure, before the view is known: the mode, its series'
//! degree, the light (fixed, or a headlight that follows the camera), depth cueing and the
//! gradient operator — resolved into a [`RenderMode`] per view.

use crate::degree::{check_k, Degree, DegreeRequest, DEFAULT_K, MAX_RENDER_LMAX};
use crate::error::{invalid, Error, Result};
use fvr_core::{norm, Vec3, VoxelModel};
use fvr_geometry::ViewBasis;
use fvr_render::RenderMode;
use fvr_sh::{GradientOperator, ShWindow, Transfer};

/// The voxel model a [`ModeRequest`] asks for unless told otherwise.
///
/// Chosen on the real scans of `../shared/data` (BENCHMARKS.md, "Voxel models"): the
/// band-limited model rings at sharp edges and at a scan's cut faces (stripes at the slice
/// period of thick-slice CT, negative mass), the linear model does not and agrees with a
/// trilinear spatial projector. Closed-form phantoms sampled finely are the band-limited
/// model's exact case: the exactness tests ask for it.
pub const DEFAULT_VOXEL_MODEL: VoxelModel = VoxelModel::Linear;

/// The kinds of image fvr renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ModeKind {
    /// Line integral of the density (an X-ray-like projection).
    Xray,
    /// Contours: boundaries seen edge-on, weighted by |∇ρ|² (Nagy, Novotni & Klein).
    Contour,
    /// Diffuse shading of boundaries by a directional light, weighted by |∇ρ|².
    Shaded,
}

impl ModeKind {
    /// The name the CLI and the EXR header use.
    pub fn name(self) -> &'static str {
        match self {
            ModeKind::Xray => "xray",
            ModeKind::Contour => "contour",
            ModeKind::Shaded => "shaded",
        }
    }
}

impl ModeKind {
    /// Every mode.
    pub const ALL: [ModeKind; 3] = [ModeKind::Xray, ModeKind::Contour, ModeKind::Shaded];
}

/// A mode parameter that only some modes read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModeParam {
    /// The contour sharpness k.
    K,
    /// The series' degree: an L or a tolerance.
    Degree,
    /// The direction of the light.
    Light,
    /// Depth cueing (A, B).
    DepthCue,
    /// The gradient operator of the SH bands.
    Gradient,
    /// The window on the series' degrees.
    ShWindow,
}

impl ModeParam {
    /// Every parameter.
    pub const ALL: [ModeParam; 6] = [
        ModeParam::K,
        ModeParam::Degree,
        ModeParam::Light,
        ModeParam::DepthCue,
        ModeParam::Gradient,
        ModeParam::ShWindow,
    ];

    /// The CLI's flag for it (the Python binding's keyword is the same name in snake case).
    pub fn flag(self) -> &'static str {
        match self {
            ModeParam::K => "--k",
            ModeParam::Degree => "--lmax/--tolerance",
            ModeParam::Light => "--light",
            ModeParam::DepthCue => "--depth-cue",
            ModeParam::Gradient => "--gradient",
            ModeParam::ShWindow => "--sh-window",
        }
    }

    /// Whether a mode of `kind` reads it: k only contours, the light only shading, depth
    /// cueing only X-ray; the degree, the gradient and the window the two SH modes (an X-ray
    /// projection has no series and reads no gradient).
    pub fn read_by(self, kind: ModeKind) -> bool {
        match self {
            ModeParam::K => kind == ModeKind::Contour,
            ModeParam::Light => kind == ModeKind::Shaded,
            ModeParam::DepthCue => kind == ModeKind::Xray,
            ModeParam::Degree | ModeParam::Gradient | ModeParam::ShWindow => kind != ModeKind::Xray,
        }
    }

    /// The Python binding's keyword for it.
    pub fn keyword(self) -> &'static str {
        match self {
            ModeParam::K => "k",
            ModeParam::Degree => "lmax/tolerance",
            ModeParam::Light => "light",
            ModeParam::DepthCue => "depth_cue",
            ModeParam::Gradient => "gradient",
            ModeParam::ShWindow => "sh_window",
        }
    }

    fn refusal(self, kinds: &[ModeKind], style: ParamStyle) -> Error {
        let readers: Vec<&str> = ModeKind::ALL
            .into_iter()
            .filter(|&k| self.read_by(k))
            .map(ModeKind::name)
            .collect();
        let asked: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
        let (name, mode) = match style {
            ParamStyle::Flag => (self.flag(), "--mode "),
            ParamStyle::ModesFlag => (self.flag(), "--modes "),
            ParamStyle::Keyword => (self.keyword(), "mode="),
        };
        invalid(format!(
            "{name} applies to {mode}{} only, not to {mode}{}: it would be ignored",
            readers.join(" or "),
            asked.join(",")
        ))
    }
}

/// How [`refuse_unread_as`] names a parameter: as the CLI's flag (the modes given by
/// `--mode`, or by `--modes` in `fvr prepare`) or the Python keyword (`mode=`, `modes`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamStyle {
    Flag,
    /// The CLI's flags, the modes given by `--modes` (`fvr prepare`).
    ModesFlag,
    Keyword,
}

/// Refuses a parameter of `given` (those the caller set) that none of the modes `kinds`
/// reads: a flag that cannot be honoured is refused, not ignored. A renderer whose user can
/// switch modes later (the viewer) keeps every parameter instead.
pub fn refuse_unread(kinds: &[ModeKind], given: &[ModeParam]) -> Result<()> {
    refuse_unread_as(kinds, given, ParamStyle::Flag)
}

/// [`refuse_unread`], the parameter named in `style`.
pub fn refuse_unread_as(kinds: &[ModeKind], given: &[ModeParam], style: ParamStyle) -> Result<()> {
    match given.iter().find(|p| !kinds.iter().any(|&k| p.read_by(k))) {
        Some(p) => Err(p.refusal(kinds, style)),
        None => Ok(()),
    }
}

/// The mode parameters a caller set, each None where not given: what the CLI's flags and
/// the Python binding's keywords fill, one place for their defaults, for merging a call's
/// parameters over a session's, and for refusing those no requested mode reads.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModeParams {
    pub k: Option<u32>,
    pub lmax: Option<usize>,
    pub tolerance: Option<f64>,
    pub light: Option<Vec3>,
    pub depth_cue: Option<(f64, f64)>,
    pub gradient: Option<GradientOperator>,
    pub voxel_model: Option<VoxelModel>,
    pub sh_window: Option<ShWindow>,
}

impl ModeParams {
    /// The parameters given that only some modes read.
    pub fn given(&self) -> Vec<ModeParam> {
        use ModeParam as P;
        [
            (P::K, self.k.is_some()),
            (P::Degree, self.lmax.is_some() || self.tolerance.is_some()),
            (P::Light, self.light.is_some()),
            (P::DepthCue, self.depth_cue.is_some()),
            (P::Gradient, self.gradient.is_some()),
            (P::ShWindow, self.sh_window.is_some()),
        ]
        .into_iter()
        .filter_map(|(p, given)| given.then_some(p))
        .collect()
    }

    /// These parameters, those not given taken from `base` (the degree as one: an L or a
    /// tolerance given here replaces both of `base`'s).
    pub fn over(&self, base: &ModeParams) -> ModeParams {
        let degree_given = self.lmax.is_some() || self.tolerance.is_some();
        let degree = if degree_given { self } else { base };
        ModeParams {
            k: self.k.or(base.k),
            lmax: degree.lmax,
            tolerance: degree.tolerance,
            light: self.light.or(base.light),
            depth_cue: self.depth_cue.or(base.depth_cue),
            gradient: self.gradient.or(base.gradient),
            voxel_model: self.voxel_model.or(base.voxel_model),
            sh_window: self.sh_window.or(base.sh_window),
        }
    }

    /// The request of a mode of `kind`, the defaults where not given (the depth cue kept
    /// only for X-ray).
    pub fn request(&self, kind: ModeKind) -> ModeRequest {
        ModeRequest {
            kind,
            k: self.k.unwrap_or(DEFAULT_K),
            degree: DegreeRequest {
                lmax: self.lmax,
                tolerance: self.tolerance,
            },
            light: self.light,
            depth_cue: self.depth_cue.filter(|_| kind == ModeKind::Xray),
            gradient: self.gradient.unwrap_or_default(),
            voxel_model: self.voxel_model.unwrap_or(DEFAULT_VOXEL_MODEL),
            sh_window: self.sh_window.unwrap_or(ShWindow::None),
        }
    }

    /// The requests of the modes `kinds` (at least one, none twice), after refusing a
    /// parameter none of them reads ([`refuse_unread_as`]) unless `keep_all` (the viewer).
    pub fn requests(
        &self,
        kinds: &[ModeKind],
        style: ParamStyle,
        keep_all: bool,
    ) -> Result<Vec<ModeRequest>> {
        let what = match style {
            ParamStyle::Flag => "--mode",
            ParamStyle::ModesFlag => "--modes",
            ParamStyle::Keyword => "modes",
        };
        if kinds.is_empty() {
            return Err(invalid(format!(
                "{what}: give at least one of xray, contour, shaded"
            )));
        }
        for (i, k) in kinds.iter().enumerate() {
            if kinds[..i].contains(k) {
                return Err(invalid(format!("{what}: {} is given twice", k.name())));
            }
        }
        if !keep_all {
            refuse_unread_as(kinds, &self.given(), style)?;
        }
        Ok(kinds.iter().map(|&k| self.request(k)).collect())
    }
}

/// A mode as asked for.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeRequest {
    pub kind: ModeKind,
    /// Contour sharpness k of sin^{2k}θ (contour mode).
    pub k: u32,
    /// The degree of the contour or shading series.
    pub degree: DegreeRequest,
    /// Direction toward the light (shaded mode); None: a headlight, −dir of every view.
    pub light: Option<Vec3>,
    /// Depth cueing (A, B) (X-ray mode): every sample weighted by A + B·s.
    pub depth_cue: Option<(f64, f64)>,
    /// Gradient operator of the SH bands.
    pub gradient: GradientOperator,
    /// The continuous model of the voxels whose projection the image is (every mode).
    pub voxel_model: VoxelModel,
    /// The window on the contour or shading series' degrees (none: the paper's truncation).
    pub sh_window: ShWindow,
}

impl Default for ModeRequest {
    fn default() -> Self {
        ModeRequest {
            kind: ModeKind::Xray,
            k: DEFAULT_K,
            degree: DegreeRequest::default(),
            light: None,
            depth_cue: None,
            gradient: GradientOperator::default(),
            voxel_model: DEFAULT_VOXEL_MODEL,
            sh_window: ShWindow::None,
        }
    }
}

impl ModeRequest {
    /// A request of `kind` with every default.
    pub fn new(kind: ModeKind) -> Self {
        ModeRequest {
            kind,
            ..Default::default()
        }
    }

    /// The degree of the mode's series (None for X-ray), after checking every value — bad
    /// values fail in every mode, not only where they are used.
    pub fn degree(&self) -> Result<Option<Degree>> {
        check_k(self.k)?;
        self.degree.validate(MAX_RENDER_LMAX)?;
        self.gradient
            .validate()
            .map_err(|e| invalid(format!("--gradient: {e}")))?;
        if self.depth_cue.is_some() && !ModeParam::DepthCue.read_by(self.kind) {
            return Err(ModeParam::DepthCue.refusal(&[self.kind], ParamStyle::Flag));
        }
        if let Some((a, b)) = self.depth_cue {
            if !(a.is_finite() && b.is_finite()) {
                return Err(invalid(format!("--depth-cue must be finite, got {a},{b}")));
            }
        }
        if let Some(l) = self.light {
            let n = norm(l);
            if !(n.is_finite() && n > 0.0) {
                return Err(invalid(format!(
                    "--light must be a non-zero direction, got {l:?}"
                )));
            }
        }
        Ok(match self.kind {
            ModeKind::Xray => None,
            ModeKind::Contour => Some(
                self.degree
                    .resolve(Transfer::Contour { k: self.k }, MAX_RENDER_LMAX)?,
            ),
            ModeKind::Shaded => Some(
                self.degree
                    .resolve(Transfer::ClampedCosine, MAX_RENDER_LMAX)?,
            ),
        })
    }

    /// The render mode for one view (a headlight follows the camera).
    pub fn for_view(&self, lmax: Option<usize>, basis: &ViewBasis) -> RenderMode {
        let lmax = lmax.unwrap_or(0);
        match self.kind {
            ModeKind::Xray => match self.depth_cue {
                None => RenderMode::Xray,
                Some((a, b)) => RenderMode::DepthCued { a, b },
            },
            ModeKind::Contour => RenderMode::Contour {
                k: self.k,
                lmax,
                window: self.sh_window,
            },
            ModeKind::Shaded => {
                let l =
                    self.light
                        .unwrap_or([-basis.forward[0], -basis.forward[1], -basis.forward[2]]);
                let n = norm(l);
                RenderMode::Shaded {
                    light: [l[0] / n, l[1] / n, l[2] / n],
                    lmax,
                    window: self.sh_window,
                }
            }
        }
    }

    /// The resolved mode: the degree chosen once, and the mode of any view from it.
    pub fn resolve(&self) -> Result<ResolvedMode> {
        Ok(ResolvedMode {
            request: self.clone(),
            degree: self.degree()?,
        })
    }
}

/// A [`ModeRequest`] whose degree is chosen: what a renderer needs.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedMode {
    pub request: ModeRequest,
    /// The series' degree (None for X-ray).
    pub degree: Option<Degree>,
}

impl ResolvedMode {
    /// The mode of one view.
    pub fn for_view(&self, basis: &ViewBasis) -> RenderMode {
        self.request.for_view(self.degree.map(|d| d.lmax), basis)
    }

    /// The bands it reads (the same for every view).
    pub fn bands(&self) -> Vec<fvr_core::Band> {
        self.for_view(&ViewBasis::new([0.0, 0.0, -1.0], None).expect("a valid view"))
            .bands()
    }
}

/// The bands that serve every mode of `modes`, each once, in the order first needed: what
/// spectra for a layered render of them hold.
pub fn bands_of(modes: &[ResolvedMode]) -> Vec<fvr_core::Band> {
    let mut bands = Vec::new();
    for b in modes.iter().flat_map(ResolvedMode::bands) {
        if !bands.contains(&b) {
            bands.push(b);
        }
    }
    bands
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each parameter is refused where no mode asked for reads it, and kept where one does.
    #[test]
    fn a_parameter_no_mode_reads_is_refused() {
        use ModeKind::*;
        for p in ModeParam::ALL {
            let readers: Vec<ModeKind> = ModeKind::ALL
                .into_iter()
                .filter(|&k| p.read_by(k))
                .collect();
            assert!(!readers.is_empty() && readers.len() < 3, "{p:?}");
            for k in ModeKind::ALL {
                let r = refuse_unread(&[k], &[p]);
                assert_eq!(r.is_ok(), readers.contains(&k), "{p:?} {k:?}");
                if let Err(e) = r {
                    let m = e.to_string();
                    assert!(m.contains(p.flag()) && m.contains(k.name()), "{m}");
                }
            }
            // Several modes: kept when any of them reads it.
            assert!(refuse_unread(&ModeKind::ALL, &[p]).is_ok(), "{p:?}");
        }
        assert!(refuse_unread(&[Xray], &[ModeParam::K]).is_err());
        assert!(refuse_unread(&[Xray, Contour], &[ModeParam::K, ModeParam::Degree]).is_ok());
        assert!(refuse_unread(&[Contour], &[ModeParam::Light]).is_err());
        assert!(refuse_unread(&[Xray], &[]).is_ok());
        let e = refuse_unread_as(
            &[Xray],
            &[ModeParam::DepthCue, ModeParam::K],
            ParamStyle::Keyword,
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "k applies to mode=contour only, not to mode=xray: it would be ignored"
        );
        // A request's own depth cue, outside X-ray, is refused as before.
        let cued = ModeRequest {
            depth_cue: Some((1.0, 0.5)),
            ..ModeRequest::new(Contour)
        };
        assert!(cued
            .degree()
            .unwrap_err()
            .to_string()
            .contains("--depth-cue"));
    }

    /// A call's parameters over a session's: each given one replaces the session's, the
    /// degree as one; the defaults fill the rest; several modes are checked together.
    #[test]
    fn mode_params_merge_default_and_refuse() {
        use ModeKind::*;
        let base = ModeParams {
            k: Some(4),
            lmax: Some(6),
            ..Default::default()
        };
        let call = ModeParams {
            tolerance: Some(0.05),
            ..Default::default()
        };
        let m = call.over(&base);
        assert_eq!((m.k, m.lmax, m.tolerance), (Some(4), None, Some(0.05)));
        let r = ModeParams::default().request(Contour);
        assert_eq!(r, ModeRequest::new(Contour));
        let cued = ModeParams {
            depth_cue: Some((1.0, 0.5)),
            ..Default::default()
        };
        let both = cued
            .requests(&[Xray, Contour], ParamStyle::Flag, false)
            .unwrap();
        assert_eq!(both[0].depth_cue, Some((1.0, 0.5)));
        assert_eq!(both[1].depth_cue, None, "kept only for X-ray");
        assert!(cued.requests(&[Contour], ParamStyle::Flag, false).is_err());
        assert!(
            cued.requests(&[Contour], ParamStyle::Flag, true).is_ok(),
            "the viewer's"
        );
        let e = base.requests(&[], ParamStyle::Keyword, false).unwrap_err();
        assert!(e.to_string().starts_with("modes: give at least one"), "{e}");
        let e = base
            .requests(&[Contour, Contour], ParamStyle::Flag, false)
            .unwrap_err();
        assert_eq!(e.to_string(), "--mode: contour is given twice");
    }

    /// X-ray, contours (even l to 4) and shading (l to 2): the density, then the contour
    /// bands, then shading's odd l = 1 bands, none twice.
    #[test]
    fn the_bands_of_several_modes_are_their_union() {
        let modes: Vec<ResolvedMode> = [ModeKind::Xray, ModeKind::Contour, ModeKind::Shaded]
            .into_iter()
            .map(|k| ModeRequest::new(k).resolve().unwrap())
            .collect();
        let all = bands_of(&modes);
        for m in &modes {
            assert!(
                m.bands().iter().all(|b| all.contains(b)),
                "{:?}",
                m.request.kind
            );
        }
        let mut dedup = all.clone();
        dedup.dedup();
        assert_eq!(dedup.len(), all.len());
        assert_eq!(all.len(), 1 + 15 + 3, "{all:?}");
        assert_eq!(all[0], fvr_core::Band::Density);
        assert_eq!(bands_of(&modes[1..2]), modes[1].bands());
    }
}

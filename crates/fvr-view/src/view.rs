//! What the viewer shows: the camera (an arcball about the volume's centre, the world origin
//! of `formats/geometry.md`), the zoom (the pixel side), the pan (a display offset), the mode
//! with its k, L and light, and the display's window/level and gamma.

use fvr::{ModeKind, NamedView, ViewBasis};
use fvr_core::{cross, dot, norm, Vec3};

/// Zoom factor of one wheel notch (the pixel side is divided by it).
pub const ZOOM_STEP: f64 = 1.1;

/// Angle by which one light key turns the light about the view's up or right axis, degrees.
pub const LIGHT_STEP_DEGREES: f64 = 15.0;

/// Rotates `v` about the unit axis `axis` by `angle` radians (Rodrigues).
pub fn rotate(v: Vec3, axis: Vec3, angle: f64) -> Vec3 {
    let (s, c) = angle.sin_cos();
    let k = cross(axis, v);
    let d = dot(axis, v) * (1.0 - c);
    std::array::from_fn(|i| v[i] * c + k[i] * s + axis[i] * d)
}

fn unit(v: Vec3) -> Option<Vec3> {
    let n = norm(v);
    (n.is_finite() && n > 0.0).then(|| v.map(|x| x / n))
}

/// The point of the arcball sphere under the window position (`x`, `y`) (pixels, y down) of
/// a window `width` × `height`: in camera coordinates (right, up, toward the viewer), on the
/// unit sphere inscribed in the window, or on its rim outside it (Shoemake's arcball).
pub fn arcball_point(x: f64, y: f64, width: usize, height: usize) -> Vec3 {
    let r = (width.min(height).max(1) as f64) / 2.0;
    let px = (x - width as f64 / 2.0) / r;
    let py = (height as f64 / 2.0 - y) / r;
    let d2 = px * px + py * py;
    if d2 <= 1.0 {
        [px, py, (1.0 - d2).sqrt()]
    } else {
        let d = d2.sqrt();
        [px / d, py / d, 0.0]
    }
}

/// The display's tone mapping: values `lo` (and below) black, `hi` (and above) white, `t^gamma`
/// between ([`fvr_exr::ToneMap`]). None until the first frame sets it automatically.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Display {
    pub map: Option<fvr_exr::ToneMap>,
    pub gamma: f64,
}

impl Default for Display {
    fn default() -> Self {
        Display {
            map: None,
            gamma: fvr::PreviewOptions::default().gamma,
        }
    }
}

impl Display {
    /// The mapping for `image`: the one set, or the preview's automatic window of `image`
    /// ([`fvr_exr::ToneMap::new`], as `fvr render --png`), with this gamma.
    pub fn map_for(&mut self, image: &fvr::Image) -> fvr_exr::ToneMap {
        let gamma = self.gamma;
        let mut m = *self.map.get_or_insert_with(|| {
            fvr_exr::ToneMap::new(
                image,
                &fvr::PreviewOptions {
                    gamma,
                    ..Default::default()
                },
            )
        });
        m.gamma = gamma;
        m
    }

    /// Level (the window's centre) and window (its width).
    pub fn level_window(&self) -> Option<(f32, f32)> {
        self.map.map(|m| ((m.lo + m.hi) / 2.0, m.hi - m.lo))
    }

    /// Moves the level by `steps` tenths of the window (up: brighter values shown black).
    pub fn shift_level(&mut self, steps: f32) {
        if let Some(m) = &mut self.map {
            let d = (m.hi - m.lo) * 0.1 * steps;
            m.lo += d;
            m.hi += d;
        }
    }

    /// Widens (`factor` > 1) or narrows the window about its level.
    pub fn scale_window(&mut self, factor: f32) {
        if let Some(m) = &mut self.map {
            let (c, w) = ((m.lo + m.hi) / 2.0, (m.hi - m.lo) * factor);
            if w.is_finite() && w > 0.0 {
                m.lo = c - w / 2.0;
                m.hi = c + w / 2.0;
            }
        }
    }

    /// Multiplies the gamma by `factor` (kept within 0.1..=10).
    pub fn scale_gamma(&mut self, factor: f64) {
        self.gamma = (self.gamma * factor).clamp(0.1, 10.0);
    }

    /// Back to the automatic window of the next frame.
    pub fn reset(&mut self) {
        self.map = None;
    }
}

/// The degrees a mode's store holds and the one shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Degree {
    /// The store's L: what L may reach without preparing another store.
    pub store: usize,
    /// The L rendered (≤ `store`).
    pub shown: usize,
}

/// Everything that decides the pixels of a render (the view, the mode and its parameters) and
/// what only the display does (pan, tone mapping).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewState {
    /// The direction the rays travel and the up vector: exactly the values the frame log and
    /// the paste-back line state, from which every render builds its [`ViewBasis`], so that
    /// `fvr render --dir … --up …` of the logged values is the same view bit for bit.
    pub dir: Vec3,
    pub up: Vec3,
    /// Pixel side in world units (the zoom).
    pub pixel: f64,
    /// The framebuffer's size: the image size of still frames.
    pub width: usize,
    pub height: usize,
    /// Display offset of the image in framebuffer pixels (the render stays centred on the
    /// volume: `fvr render` has no image offset).
    pub pan: [f64; 2],
    pub mode: ModeKind,
    /// Contour sharpness k.
    pub k: u32,
    /// Contour and shading degrees.
    pub contour: Degree,
    pub shaded: Degree,
    /// Direction toward the light in shaded mode (None: a headlight, −dir).
    pub light: Option<Vec3>,
    pub display: Display,
}

impl ViewState {
    /// The camera basis of the current view.
    pub fn basis(&self) -> ViewBasis {
        ViewBasis::new(self.dir, Some(self.up)).expect("the viewer keeps dir and up orthonormal")
    }

    /// Sets the view to `basis` (its forward and up vectors).
    pub fn set_basis(&mut self, basis: &ViewBasis) {
        self.dir = basis.forward;
        self.up = basis.up;
    }

    /// Resets the camera to a named radiographic view.
    pub fn named(&mut self, view: NamedView) {
        self.set_basis(&view.basis());
    }

    /// Turns the volume as an arcball dragged from window position `from` to `to` would: the
    /// volume follows the pointer, so the camera turns the other way about the volume's
    /// centre. Returns whether the view changed.
    pub fn drag_rotate(&mut self, from: (f64, f64), to: (f64, f64)) -> bool {
        let p0 = arcball_point(from.0, from.1, self.width, self.height);
        let p1 = arcball_point(to.0, to.1, self.width, self.height);
        let Some(axis_cam) = unit(cross(p0, p1)) else {
            return false;
        };
        let angle = dot(p0, p1).clamp(-1.0, 1.0).acos();
        if angle == 0.0 {
            return false;
        }
        let b = self.basis();
        let toward = b.forward.map(|x| -x);
        let axis: Vec3 = std::array::from_fn(|i| {
            axis_cam[0] * b.right[i] + axis_cam[1] * b.up[i] + axis_cam[2] * toward[i]
        });
        let Some(axis) = unit(axis) else { return false };
        let dir = rotate(b.forward, axis, -angle);
        let up = rotate(b.up, axis, -angle);
        match ViewBasis::new(dir, Some(up)) {
            Ok(nb) => {
                self.set_basis(&nb);
                true
            }
            Err(_) => false,
        }
    }

    /// Zooms by `notches` wheel notches (positive: in, a smaller pixel).
    pub fn zoom(&mut self, notches: f64) -> bool {
        let p = self.pixel / ZOOM_STEP.powf(notches);
        if p.is_finite() && p > 0.0 && p != self.pixel {
            self.pixel = p;
            true
        } else {
            false
        }
    }

    /// Pans the display by (`dx`, `dy`) framebuffer pixels.
    pub fn pan_by(&mut self, dx: f64, dy: f64) {
        self.pan[0] += dx;
        self.pan[1] += dy;
    }

    /// The degree of the current mode (None for X-ray).
    pub fn degree(&self) -> Option<Degree> {
        match self.mode {
            ModeKind::Xray => None,
            ModeKind::Contour => Some(self.contour),
            ModeKind::Shaded => Some(self.shaded),
        }
    }

    /// Changes L by `steps` steps within what the store holds: contours use even degrees
    /// only (their odd bands are zero), shading every degree from 1. Returns whether it
    /// changed.
    pub fn step_lmax(&mut self, steps: i32) -> bool {
        let (d, step, min) = match self.mode {
            ModeKind::Xray => return false,
            ModeKind::Contour => (&mut self.contour, 2i64, 0i64),
            ModeKind::Shaded => (&mut self.shaded, 1, 1),
        };
        let l = (d.shown as i64 + step * steps as i64).clamp(min, d.store as i64) as usize;
        let changed = l != d.shown;
        d.shown = l;
        changed
    }

    /// Changes k by `steps` within 1..=[`fvr::MAX_K`] (contour mode only).
    pub fn step_k(&mut self, steps: i32) -> bool {
        if self.mode != ModeKind::Contour {
            return false;
        }
        let k = (self.k as i64 + steps as i64).clamp(1, fvr::MAX_K as i64) as u32;
        let changed = k != self.k;
        self.k = k;
        changed
    }

    /// Turns the light (shaded mode) by `right_steps` steps about the view's up axis and
    /// `up_steps` about its right axis ([`LIGHT_STEP_DEGREES`] each); a headlight becomes a
    /// fixed light first.
    pub fn turn_light(&mut self, right_steps: i32, up_steps: i32) -> bool {
        if self.mode != ModeKind::Shaded {
            return false;
        }
        let b = self.basis();
        let mut l = self.light.unwrap_or(b.forward.map(|x| -x));
        let a = LIGHT_STEP_DEGREES.to_radians();
        l = rotate(l, b.up, a * right_steps as f64);
        l = rotate(l, b.right, -a * up_steps as f64);
        self.light = unit(l);
        true
    }

    /// The library's mode request for the current mode, k, L and light; `base` carries what
    /// the viewer does not change (gradient, voxel model, SH window).
    pub fn mode_request(&self, base: &fvr::ModeRequest) -> fvr::ModeRequest {
        fvr::ModeRequest {
            kind: self.mode,
            k: self.k,
            degree: fvr::DegreeRequest {
                lmax: self.degree().map(|d| d.shown),
                tolerance: None,
            },
            light: if self.mode == ModeKind::Shaded {
                self.light
            } else {
                None
            },
            depth_cue: None,
            ..base.clone()
        }
    }

    /// The image grid of a frame rendered `scale` times coarser than the framebuffer (1: the
    /// framebuffer's own grid).
    pub fn grid(&self, scale: usize) -> fvr::ImageGrid {
        let s = scale.max(1);
        fvr::ImageGrid {
            width: self.width.div_ceil(s),
            height: self.height.div_ceil(s),
            pixel: self.pixel * s as f64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> ViewState {
        let mut s = ViewState {
            dir: [0.0; 3],
            up: [0.0; 3],
            pixel: 1.0,
            width: 200,
            height: 200,
            pan: [0.0; 2],
            mode: ModeKind::Contour,
            k: 8,
            contour: Degree { store: 4, shown: 4 },
            shaded: Degree { store: 2, shown: 2 },
            light: None,
            display: Display::default(),
        };
        s.named(NamedView::Ap);
        s
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < 1e-9)
    }

    #[test]
    fn a_horizontal_drag_across_the_sphere_turns_the_view_about_up() {
        let mut s = state();
        let before = s.basis();
        // From the centre to the rim on the right: a quarter turn about the up axis.
        assert!(s.drag_rotate((100.0, 100.0), (200.0, 100.0)));
        let after = s.basis();
        assert!(close(after.up, before.up), "{:?}", after.up);
        // The volume turns right, so its left side faces the camera, which looks from there
        // along the former right.
        assert!(close(after.forward, before.right), "{:?}", after.forward);
        // And back.
        assert!(s.drag_rotate((200.0, 100.0), (100.0, 100.0)));
        assert!(close(s.basis().forward, before.forward));
    }

    #[test]
    fn the_basis_is_rebuilt_bit_for_bit_from_the_logged_values() {
        let mut s = state();
        s.drag_rotate((90.0, 80.0), (130.0, 111.0));
        s.drag_rotate((10.0, 180.0), (60.0, 20.0));
        let b = s.basis();
        // What the log prints and `fvr render --dir --up` parses back.
        let dir: Vec<f64> = s
            .dir
            .iter()
            .map(|v| v.to_string().parse().unwrap())
            .collect();
        let up: Vec<f64> =
            s.up.iter()
                .map(|v| v.to_string().parse().unwrap())
                .collect();
        let again = ViewBasis::new([dir[0], dir[1], dir[2]], Some([up[0], up[1], up[2]])).unwrap();
        assert_eq!(again, b);
        assert!((norm(b.forward) - 1.0).abs() < 1e-12 && dot(b.forward, b.up).abs() < 1e-12);
    }

    #[test]
    fn no_motion_is_no_change() {
        let mut s = state();
        assert!(!s.drag_rotate((50.0, 50.0), (50.0, 50.0)));
        assert!(!s.zoom(0.0));
        assert!(s.zoom(1.0) && (s.pixel - 1.0 / ZOOM_STEP).abs() < 1e-15);
    }

    #[test]
    fn l_and_k_stay_within_what_the_store_holds() {
        let mut s = state();
        assert!(!s.step_lmax(1), "L = 4 is the store's");
        assert!(s.step_lmax(-1) && s.contour.shown == 2);
        assert!(s.step_lmax(-5) && s.contour.shown == 0);
        assert!(s.step_k(-100) && s.k == 1 && !s.step_k(-1));
        s.mode = ModeKind::Shaded;
        assert!(s.step_lmax(-3) && s.shaded.shown == 1);
        assert!(!s.step_k(1), "k is a contour parameter");
        s.mode = ModeKind::Xray;
        assert!(!s.step_lmax(1));
    }

    #[test]
    fn the_light_turns_from_the_headlight() {
        let mut s = state();
        s.mode = ModeKind::Shaded;
        assert!(s.turn_light(6, 0));
        let l = s.light.unwrap();
        // Six steps of 15° about up: the headlight (−dir) moved to a quarter turn.
        assert!(dot(l, s.basis().forward).abs() < 1e-9, "{l:?}");
        let r = s.mode_request(&fvr::ModeRequest::new(ModeKind::Shaded));
        assert_eq!(r.light, Some(l));
        assert_eq!(r.degree.lmax, Some(2));
    }

    #[test]
    fn a_coarser_draft_grid_covers_the_same_field() {
        let mut s = state();
        s.width = 223;
        s.height = 100;
        let g = s.grid(2);
        assert_eq!((g.width, g.height, g.pixel), (112, 50, 2.0));
        assert_eq!(s.grid(1).width, 223);
    }

    #[test]
    fn window_and_level_move_the_display_map() {
        let mut d = Display::default();
        let img = fvr::Image::from_fn(4, 1, |x, _| x as f32);
        let m = d.map_for(&img);
        assert_eq!((m.lo, m.hi), (0.0, 3.0));
        let near = |d: &Display, l: f32, w: f32| {
            let (a, b) = d.level_window().unwrap();
            (a - l).abs() < 1e-5 && (b - w).abs() < 1e-5
        };
        d.shift_level(1.0);
        assert!(near(&d, 1.8, 3.0), "{:?}", d.level_window());
        d.scale_window(2.0);
        assert!(near(&d, 1.8, 6.0), "{:?}", d.level_window());
        d.scale_gamma(2.0);
        assert_eq!(d.map_for(&img).gamma, 2.0 / 2.2);
        d.reset();
        assert_eq!(d.map_for(&img).hi, 3.0);
    }
}

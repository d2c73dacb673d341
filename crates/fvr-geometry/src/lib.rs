//! The coordinate contract of `formats/geometry.md`: camera bases for views and the pixel grid
//! of the output image.
//!
//! Every stage that maps between the volume, the view and the image goes through this crate,
//! so that the Fourier projector and the spatial reference agree by construction on where a
//! pixel is, and differ only in how they integrate.

use std::fmt;

pub use fvr_core::vec::{cross, dot, norm, Vec3};

/// Errors in view or image parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    #[error("{what} must be a non-zero, finite vector, got {value:?}")]
    BadVector { what: &'static str, value: Vec3 },
    #[error("image size must be at least 1x1, got {0}x{1}")]
    BadSize(usize, usize),
    #[error("pixel size must be finite and positive, got {0}")]
    BadPixel(f64),
    #[error("cannot parse {what} from {text:?}: {why}")]
    Parse {
        what: &'static str,
        text: String,
        why: String,
    },
}

fn normalized(v: Vec3, what: &'static str) -> Result<Vec3, GeometryError> {
    let n = norm(v);
    if !n.is_finite() || n == 0.0 || v.iter().any(|c| !c.is_finite()) {
        return Err(GeometryError::BadVector { what, value: v });
    }
    Ok([v[0] / n, v[1] / n, v[2] / n])
}

/// The orthonormal camera basis of one view.
///
/// `forward` is the direction the rays travel, `right` grows with the column index and `up`
/// points to row 0 of the image. By construction
/// `right = normalize(forward × up_hint)` and `up = right × forward`, so (right, up, −forward)
/// is right-handed: a viewer looking along `forward` sees `right` to the right and `up` upward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewBasis {
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    /// The up hint actually used (the default or the user's, normalised), kept so image headers
    /// can record the view exactly as it was asked for.
    pub up_hint: Vec3,
}

/// Default up hint: +y.
pub const DEFAULT_UP: Vec3 = [0.0, 1.0, 0.0];
/// Up hint used when the direction is parallel to the default (or to the given) up: +z.
pub const FALLBACK_UP: Vec3 = [0.0, 0.0, 1.0];

/// |sin| of the angle below which a direction counts as parallel to the up hint.
const PARALLEL_TOLERANCE: f64 = 1e-9;

impl ViewBasis {
    /// The basis for rays travelling along `dir` with the up hint `up` (default +y; +z when
    /// `dir` is parallel to the hint).
    pub fn new(dir: Vec3, up: Option<Vec3>) -> Result<Self, GeometryError> {
        let forward = normalized(dir, "view direction")?;
        let hint = match up {
            Some(u) => normalized(u, "up vector")?,
            None => DEFAULT_UP,
        };
        let mut r = cross(forward, hint);
        let mut used = hint;
        if norm(r) < PARALLEL_TOLERANCE {
            used = FALLBACK_UP;
            r = cross(forward, used);
            if norm(r) < PARALLEL_TOLERANCE {
                // Only reachable with a user-given up hint parallel to dir and dir along z.
                used = DEFAULT_UP;
                r = cross(forward, used);
            }
        }
        let right = normalized(r, "right vector")?;
        let upv = cross(right, forward);
        Ok(ViewBasis {
            forward,
            right,
            up: upv,
            up_hint: used,
        })
    }
}

/// A view named as radiographers name them, in the LPS patient frame (+x the patient's left,
/// +y posterior, +z superior; `formats/geometry.md`, "Named views").
///
/// The name says which way the rays travel (AP: entering the patient's front, leaving the
/// back; a left lateral: the patient's left side against the detector, rays from the right to
/// the left). The image is what fvr always shows: the view of an eye looking along the rays
/// (the beam's-eye view of radiotherapy DRRs). For AP that is also how a radiograph is read
/// (the patient's left on the image's right). A PA or lateral radiograph is read from the
/// detector side, the mirror image: in xray and contour modes, whose images do not depend on
/// which way along a line the rays travel, that reading is exactly the opposite view (`ap` for
/// a PA film as read, `lat-right` for a left lateral film as read). The axial views put
/// anterior at the top.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NamedView {
    /// Anterior–posterior: rays +y; the patient's left on the image's right, head up.
    Ap,
    /// Posterior–anterior: rays −y, seen from behind; the patient's right on the image's
    /// right, head up.
    Pa,
    /// Left lateral: rays +x (right to left); anterior on the image's right, head up.
    LatLeft,
    /// Right lateral: rays −x (left to right); posterior on the image's right, head up.
    LatRight,
    /// Axial as CT is displayed (the radiological convention): seen from the feet, rays +z;
    /// anterior up, the patient's left on the image's right. Also `axial-inferior`.
    Axial,
    /// Axial seen from above the head, rays −z; anterior up, the patient's right on the
    /// image's right.
    AxialSuperior,
}

impl NamedView {
    /// Every named view, in the order `--help` lists them.
    pub const ALL: [NamedView; 6] = [
        NamedView::Ap,
        NamedView::Pa,
        NamedView::LatLeft,
        NamedView::LatRight,
        NamedView::Axial,
        NamedView::AxialSuperior,
    ];

    /// The name `--view` takes.
    pub fn name(self) -> &'static str {
        match self {
            NamedView::Ap => "ap",
            NamedView::Pa => "pa",
            NamedView::LatLeft => "lat-left",
            NamedView::LatRight => "lat-right",
            NamedView::Axial => "axial",
            NamedView::AxialSuperior => "axial-superior",
        }
    }

    /// The names, comma-separated (for messages and help).
    pub fn names() -> String {
        Self::ALL.map(|v| v.name()).join(", ")
    }

    /// The direction the rays travel and the up hint, in LPS.
    pub fn dir_up(self) -> (Vec3, Vec3) {
        const S: Vec3 = [0.0, 0.0, 1.0];
        const A: Vec3 = [0.0, -1.0, 0.0];
        match self {
            NamedView::Ap => ([0.0, 1.0, 0.0], S),
            NamedView::Pa => ([0.0, -1.0, 0.0], S),
            NamedView::LatLeft => ([1.0, 0.0, 0.0], S),
            NamedView::LatRight => ([-1.0, 0.0, 0.0], S),
            NamedView::Axial => ([0.0, 0.0, 1.0], A),
            NamedView::AxialSuperior => ([0.0, 0.0, -1.0], A),
        }
    }

    /// The camera basis.
    pub fn basis(self) -> ViewBasis {
        let (dir, up) = self.dir_up();
        ViewBasis::new(dir, Some(up)).expect("named views are orthogonal unit vectors")
    }
}

impl fmt::Display for NamedView {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for NamedView {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let t = s.trim().to_ascii_lowercase();
        if t == "axial-inferior" {
            return Ok(NamedView::Axial);
        }
        Self::ALL
            .into_iter()
            .find(|v| v.name() == t)
            .ok_or_else(|| format!("unknown view {s:?}: expected one of {}", Self::names()))
    }
}

/// The pixel grid of an output image: `width`×`height` square pixels of side `pixel` world
/// units, column index along `right`, row 0 at the top (largest `up`), the world origin at
/// pixel centre ((W−1)/2, (H−1)/2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageGrid {
    pub width: usize,
    pub height: usize,
    pub pixel: f64,
}

impl ImageGrid {
    pub fn new(width: usize, height: usize, pixel: f64) -> Result<Self, GeometryError> {
        if width == 0 || height == 0 {
            return Err(GeometryError::BadSize(width, height));
        }
        if !pixel.is_finite() || pixel <= 0.0 {
            return Err(GeometryError::BadPixel(pixel));
        }
        Ok(ImageGrid {
            width,
            height,
            pixel,
        })
    }

    /// The default grid for a volume of the given extent (Nd·sd per axis) and spacing: pixel =
    /// the smallest spacing, and a square image wide enough for the projection of the whole box
    /// in every view (its diagonal), plus one pixel so the interpolated support fits too.
    pub fn default_for(
        extent: Vec3,
        spacing: Vec3,
        pixel: Option<f64>,
    ) -> Result<Self, GeometryError> {
        let p = pixel.unwrap_or_else(|| spacing.iter().cloned().fold(f64::INFINITY, f64::min));
        if !p.is_finite() || p <= 0.0 {
            return Err(GeometryError::BadPixel(p));
        }
        let n = (norm(extent) / p).ceil() as usize + 1;
        ImageGrid::new(n, n, p)
    }

    /// Offset of pixel column `col` from the image centre along `right`, in world units.
    #[inline]
    pub fn x_of_col(&self, col: usize) -> f64 {
        (col as f64 - (self.width as f64 - 1.0) / 2.0) * self.pixel
    }

    /// Offset of pixel row `row` from the image centre along `up`, in world units (row 0 is
    /// the top, so this decreases with `row`).
    #[inline]
    pub fn y_of_row(&self, row: usize) -> f64 {
        ((self.height as f64 - 1.0) / 2.0 - row as f64) * self.pixel
    }

    /// World position of the centre of pixel (col, row) on the plane through the origin.
    #[inline]
    pub fn world_of_pixel(&self, basis: &ViewBasis, col: usize, row: usize) -> Vec3 {
        let x = self.x_of_col(col);
        let y = self.y_of_row(row);
        std::array::from_fn(|d| x * basis.right[d] + y * basis.up[d])
    }

    /// The OpenEXR standard camera of this orthographic view, `(worldToCamera, worldToNDC)`,
    /// as 4×4 matrices stored row by row and applied to row vectors (`p' = (x, y, z, 1)·M`,
    /// Imath's convention). Camera space is OpenEXR's (left-handed): x along `right`, y along
    /// `up`, z along `forward` (the rays' direction), its origin `distance` world units before
    /// the world origin, so points of a volume within that distance of the origin have z > 0.
    /// NDC maps the image's top-left corner (the outer edge of pixel 0, 0) to (0, 0) and its
    /// bottom-right corner to (1, 1); its z is the camera-space z.
    pub fn camera_matrices(&self, basis: &ViewBasis, distance: f64) -> ([f64; 16], [f64; 16]) {
        let (r, u, f) = (basis.right, basis.up, basis.forward);
        let mut cam = [0.0; 16];
        for d in 0..3 {
            cam[4 * d] = r[d];
            cam[4 * d + 1] = u[d];
            cam[4 * d + 2] = f[d];
        }
        cam[14] = distance;
        cam[15] = 1.0;
        // NDC from camera space: x/(pixel·W) + 1/2, −y/(pixel·H) + 1/2, z.
        let (sx, sy) = (
            1.0 / (self.pixel * self.width as f64),
            -1.0 / (self.pixel * self.height as f64),
        );
        let mut ndc = [0.0; 16];
        for row in 0..4 {
            let c = &cam[4 * row..4 * row + 4];
            let w = c[3];
            ndc[4 * row] = c[0] * sx + 0.5 * w;
            ndc[4 * row + 1] = c[1] * sy + 0.5 * w;
            ndc[4 * row + 2] = c[2];
            ndc[4 * row + 3] = w;
        }
        (cam, ndc)
    }

    /// For every pixel (row by row, top row first), the fraction of `samples`×`samples`
    /// evenly spread rays through it (in the direction `forward`) that meet the box
    /// `|x| ≤ half[0]`, `|y| ≤ half[1]`, `|z| ≤ half[2]`: the box's shadow, antialiased.
    pub fn box_coverage(&self, basis: &ViewBasis, half: Vec3, samples: usize) -> Vec<f32> {
        let s = samples.max(1);
        let f = basis.forward;
        let meets = |q: Vec3| {
            let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
            for d in 0..3 {
                if f[d] == 0.0 {
                    if q[d].abs() > half[d] {
                        return false;
                    }
                } else {
                    let a = (-half[d] - q[d]) / f[d];
                    let b = (half[d] - q[d]) / f[d];
                    lo = lo.max(a.min(b));
                    hi = hi.min(a.max(b));
                }
            }
            lo <= hi
        };
        let offsets: Vec<f64> = (0..s)
            .map(|i| ((i as f64 + 0.5) / s as f64 - 0.5) * self.pixel)
            .collect();
        let mut out = Vec::with_capacity(self.width * self.height);
        for row in 0..self.height {
            for col in 0..self.width {
                let (x, y) = (self.x_of_col(col), self.y_of_row(row));
                let mut hits = 0usize;
                for dy in &offsets {
                    for dx in &offsets {
                        let q = std::array::from_fn(|d| {
                            (x + dx) * basis.right[d] + (y - dy) * basis.up[d]
                        });
                        hits += usize::from(meets(q));
                    }
                }
                out.push(hits as f32 / (s * s) as f32);
            }
        }
        out
    }
}

/// The views of a turntable: `n` directions circling `axis` at `elevation_deg` above the plane
/// perpendicular to it, each with `axis` as its up hint:
/// the camera of frame i sits at cos(e)·(cos θᵢ·e₁ + sin θᵢ·e₂) + sin(e)·a with θᵢ = 2πi/n,
/// e₁ the unit vector of −y perpendicular to a (−z if a ∥ y) and e₂ = a × e₁, and the rays
/// travel from the camera through the origin. For a = +z (superior in LPS) frame 0 is the
/// anterior–posterior view ([`NamedView::Ap`]) and frame n/4 looks from the patient's left,
/// rays left to right ([`NamedView::LatRight`], a right lateral).
pub fn turntable(
    n: usize,
    axis: Vec3,
    elevation_deg: f64,
) -> Result<Vec<ViewBasis>, GeometryError> {
    let a = normalized(axis, "turntable axis")?;
    if !elevation_deg.is_finite() || elevation_deg.abs() >= 90.0 {
        return Err(GeometryError::Parse {
            what: "elevation",
            text: elevation_deg.to_string(),
            why: "must be strictly between -90 and 90 degrees".into(),
        });
    }
    let project = |v: Vec3| -> Vec3 {
        let d = dot(v, a);
        [v[0] - d * a[0], v[1] - d * a[1], v[2] - d * a[2]]
    };
    let mut e1 = project([0.0, -1.0, 0.0]);
    if norm(e1) < 1e-6 {
        e1 = project([0.0, 0.0, -1.0]);
    }
    let e1 = normalized(e1, "turntable reference")?;
    let e2 = cross(a, e1);
    let (se, ce) = elevation_deg.to_radians().sin_cos();
    (0..n)
        .map(|i| {
            let (s, c) = (2.0 * std::f64::consts::PI * i as f64 / n as f64).sin_cos();
            let cam: Vec3 = std::array::from_fn(|d| ce * (c * e1[d] + s * e2[d]) + se * a[d]);
            ViewBasis::new([-cam[0], -cam[1], -cam[2]], Some(a))
        })
        .collect()
}

/// Parses a views file: one view per line, `dx,dy,dz` or `dx,dy,dz,ux,uy,uz`; blank lines and
/// lines starting with `#` are skipped. Errors name the line.
pub fn parse_views(text: &str) -> Result<Vec<ViewBasis>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let nums: Vec<f64> = line
            .split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| {
                format!(
                    "line {}: expected numbers separated by commas, got {line:?}",
                    n + 1
                )
            })?;
        let (dir, up) = match nums.as_slice() {
            [x, y, z] => ([*x, *y, *z], None),
            [x, y, z, a, b, c] => ([*x, *y, *z], Some([*a, *b, *c])),
            _ => {
                return Err(format!(
                    "line {}: expected 3 or 6 numbers, got {}",
                    n + 1,
                    nums.len()
                ))
            }
        };
        out.push(ViewBasis::new(dir, up).map_err(|e| format!("line {}: {e}", n + 1))?);
    }
    if out.is_empty() {
        return Err("no views in the file".into());
    }
    Ok(out)
}

/// Parses `X,Y,Z` into a vector (used for `--dir`, `--up`, `--light`).
pub fn parse_vec3(text: &str, what: &'static str) -> Result<Vec3, GeometryError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let err = |why: String| GeometryError::Parse {
        what,
        text: text.to_string(),
        why,
    };
    if parts.len() != 3 {
        return Err(err(format!(
            "expected three comma-separated numbers, got {}",
            parts.len()
        )));
    }
    let mut v = [0.0; 3];
    for (d, p) in parts.iter().enumerate() {
        v[d] = p
            .parse::<f64>()
            .map_err(|e| err(format!("{p:?} is not a number ({e})")))?;
        if !v[d].is_finite() {
            return Err(err(format!("{p:?} is not finite")));
        }
    }
    Ok(v)
}

/// An image size as given on the command line: `W` (square) or `WxH`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageSize {
    pub width: usize,
    pub height: usize,
}

impl std::str::FromStr for ImageSize {
    type Err = GeometryError;
    fn from_str(text: &str) -> Result<Self, GeometryError> {
        let err = |why: &str| GeometryError::Parse {
            what: "image size",
            text: text.to_string(),
            why: why.to_string(),
        };
        let (w, h) = match text.split_once(['x', 'X']) {
            Some((w, h)) => (w, h),
            None => (text, text),
        };
        let w: usize = w
            .trim()
            .parse()
            .map_err(|_| err("expected W or WxH with positive integers"))?;
        let h: usize = h
            .trim()
            .parse()
            .map_err(|_| err("expected W or WxH with positive integers"))?;
        if w == 0 || h == 0 {
            return Err(err("width and height must be at least 1"));
        }
        if w > 65536 || h > 65536 {
            return Err(err("width and height are limited to 65536"));
        }
        Ok(ImageSize {
            width: w,
            height: h,
        })
    }
}

impl fmt::Display for ImageSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (0..3).all(|d| (a[d] - b[d]).abs() < 1e-12)
    }

    /// Where the patient's left (+x), posterior (+y) and superior (+z) land in each named
    /// view's image: (image right, image top) as LPS letters.
    #[test]
    fn named_views_put_the_patient_where_radiographers_expect() {
        let letter = |v: Vec3| -> &str {
            let i = (0..3).find(|&d| v[d].abs() > 0.5).unwrap();
            match (i, v[i] > 0.0) {
                (0, true) => "L",
                (0, false) => "R",
                (1, true) => "P",
                (1, false) => "A",
                (2, true) => "S",
                _ => "I",
            }
        };
        for (view, rays, right, top) in [
            // AP as read: the patient's right on the image's left, head up.
            (NamedView::Ap, "P", "L", "S"),
            // PA seen from the source, behind the patient.
            (NamedView::Pa, "A", "R", "S"),
            // Left lateral: rays from the patient's right to the left.
            (NamedView::LatLeft, "L", "A", "S"),
            (NamedView::LatRight, "R", "P", "S"),
            // Axial as CT is read: from the feet, anterior up, the patient's left on the right.
            (NamedView::Axial, "S", "L", "A"),
            (NamedView::AxialSuperior, "I", "R", "A"),
        ] {
            let b = view.basis();
            assert_eq!(letter(b.forward), rays, "{view}: rays");
            assert_eq!(letter(b.right), right, "{view}: image right");
            assert_eq!(letter(b.up), top, "{view}: image top");
            assert_eq!(view.name().parse::<NamedView>(), Ok(view));
        }
        // A PA or lateral film as read (from the detector side) is the opposite view.
        for (a, b) in [
            (NamedView::Ap, NamedView::Pa),
            (NamedView::LatLeft, NamedView::LatRight),
        ] {
            let (a, b) = (a.basis(), b.basis());
            assert!(close(a.forward, b.forward.map(|x| -x)) && close(a.up, b.up));
            assert!(close(a.right, b.right.map(|x| -x)));
        }
        assert_eq!("Axial-Inferior".parse::<NamedView>(), Ok(NamedView::Axial));
        let e = "lateral".parse::<NamedView>().unwrap_err();
        assert!(
            e.contains("lat-left") && e.contains("axial-superior"),
            "{e}"
        );
        // The turntable's frame 0 is AP and frame n/4 the right lateral, as documented.
        let t = turntable(4, [0.0, 0.0, 1.0], 0.0).unwrap();
        assert!(close(t[0].forward, NamedView::Ap.basis().forward));
        assert!(close(t[1].forward, NamedView::LatRight.basis().forward));
        assert!(close(t[1].right, NamedView::LatRight.basis().right));
    }

    #[test]
    fn minus_z_gives_plus_x_right_and_plus_y_up() {
        let b = ViewBasis::new([0.0, 0.0, -1.0], None).unwrap();
        assert!(close(b.right, [1.0, 0.0, 0.0]), "{:?}", b.right);
        assert!(close(b.up, [0.0, 1.0, 0.0]), "{:?}", b.up);
    }

    #[test]
    fn direction_parallel_to_up_falls_back_to_z() {
        let b = ViewBasis::new([0.0, -3.0, 0.0], None).unwrap();
        assert_eq!(b.up_hint, FALLBACK_UP);
        // f = -y, hint +z: r = f × z = (-y) × z = -x; u = r × f = (-x) × (-y) = +z.
        assert!(close(b.right, [-1.0, 0.0, 0.0]), "{:?}", b.right);
        assert!(close(b.up, [0.0, 0.0, 1.0]), "{:?}", b.up);
    }

    #[test]
    fn basis_is_orthonormal_and_right_handed_for_oblique_views() {
        for dir in [[1.0, 2.0, 3.0], [-0.3, 0.1, 0.9], [1e-8, 1.0, 0.0]] {
            let b = ViewBasis::new(dir, Some([0.2, 1.0, -0.1])).unwrap();
            for (a, c) in [(b.right, b.up), (b.up, b.forward), (b.right, b.forward)] {
                assert!(dot(a, c).abs() < 1e-12);
            }
            for v in [b.right, b.up, b.forward] {
                assert!((norm(v) - 1.0).abs() < 1e-12);
            }
            // right × up = −forward
            let c = cross(b.right, b.up);
            assert!(close(c, [-b.forward[0], -b.forward[1], -b.forward[2]]));
        }
    }

    #[test]
    fn zero_and_nan_vectors_are_errors() {
        assert!(ViewBasis::new([0.0, 0.0, 0.0], None).is_err());
        assert!(ViewBasis::new([f64::NAN, 0.0, 1.0], None).is_err());
        assert!(ViewBasis::new([0.0, 0.0, 1.0], Some([0.0, 0.0, 0.0])).is_err());
    }

    #[test]
    fn origin_projects_to_the_pixel_centre() {
        for (w, h) in [(5, 4), (6, 7), (1, 1)] {
            let g = ImageGrid::new(w, h, 0.5).unwrap();
            let cx = (w as f64 - 1.0) / 2.0;
            let cy = (h as f64 - 1.0) / 2.0;
            assert_eq!(g.x_of_col(0), -cx * 0.5);
            assert_eq!(g.y_of_row(0), cy * 0.5, "row 0 is the top");
            assert!(g.y_of_row(h - 1) <= 0.0);
        }
    }

    #[test]
    fn turntable_about_z_starts_anterior_posterior() {
        let views = turntable(4, [0.0, 0.0, 1.0], 0.0).unwrap();
        assert!(
            close(views[0].forward, [0.0, 1.0, 0.0]),
            "{:?}",
            views[0].forward
        );
        assert!(
            close(views[1].forward, [-1.0, 0.0, 0.0]),
            "{:?}",
            views[1].forward
        );
        assert!(close(views[0].up, [0.0, 0.0, 1.0]));
        let tilted = turntable(3, [0.0, 1.0, 0.0], 30.0).unwrap();
        for v in &tilted {
            assert!(
                (dot(v.forward, [0.0, 1.0, 0.0]) + 0.5).abs() < 1e-12,
                "elevation 30°"
            );
        }
        assert!(turntable(2, [0.0; 3], 0.0).is_err());
        assert!(turntable(2, [0.0, 0.0, 1.0], 90.0).is_err());
    }

    #[test]
    fn parses_views_files() {
        let v = parse_views("# views\n0,0,-1\n\n1,0,0,0,0,1\n").unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[1].up_hint, [0.0, 0.0, 1.0]);
        assert!(parse_views("1,2\n").unwrap_err().contains("line 1"));
        assert!(parse_views("0,0,0\n").unwrap_err().contains("line 1"));
        assert!(parse_views("").is_err());
    }

    #[test]
    fn parses_sizes_and_vectors() {
        assert_eq!(
            "64".parse::<ImageSize>().unwrap(),
            ImageSize {
                width: 64,
                height: 64
            }
        );
        assert_eq!(
            "3x5".parse::<ImageSize>().unwrap(),
            ImageSize {
                width: 3,
                height: 5
            }
        );
        assert!("0x5".parse::<ImageSize>().is_err());
        assert!("ax5".parse::<ImageSize>().is_err());
        assert_eq!(parse_vec3("1, 2,-3", "dir").unwrap(), [1.0, 2.0, -3.0]);
        assert!(parse_vec3("1,2", "dir").is_err());
        assert!(parse_vec3("1,2,inf", "dir").is_err());
    }
    /// The camera matrices put each pixel centre's world point at its pixel in NDC and at
    /// x = offset along right, y along up, z = distance + depth in camera space.
    #[test]
    fn camera_matrices_map_pixels_to_ndc() {
        let apply = |m: &[f64; 16], p: Vec3| -> [f64; 3] {
            std::array::from_fn(|c| p[0] * m[c] + p[1] * m[4 + c] + p[2] * m[8 + c] + m[12 + c])
        };
        let basis = ViewBasis::new([0.3, 1.0, -0.2], Some([0.0, 0.0, 1.0])).unwrap();
        let grid = ImageGrid::new(9, 5, 0.7).unwrap();
        let (cam, ndc) = grid.camera_matrices(&basis, 100.0);
        assert_eq!(cam[15], 1.0);
        for (col, row) in [(0, 0), (8, 4), (3, 1)] {
            for depth in [-2.0, 0.0, 5.0] {
                let on_plane = grid.world_of_pixel(&basis, col, row);
                let p: Vec3 = std::array::from_fn(|d| on_plane[d] + depth * basis.forward[d]);
                let c = apply(&cam, p);
                assert!((c[0] - grid.x_of_col(col)).abs() < 1e-12);
                assert!((c[1] - grid.y_of_row(row)).abs() < 1e-12);
                assert!((c[2] - (100.0 + depth)).abs() < 1e-12);
                let n = apply(&ndc, p);
                assert!((n[0] - (col as f64 + 0.5) / 9.0).abs() < 1e-12, "{n:?}");
                assert!((n[1] - (row as f64 + 0.5) / 5.0).abs() < 1e-12, "{n:?}");
            }
        }
    }

    /// Looking down −z at a box, the shadow is the box's x–y rectangle: full inside, empty
    /// outside, a half-covered pixel at an edge through pixel centres; an oblique view of a
    /// cube covers the hexagon's area.
    #[test]
    fn box_coverage_is_the_shadow() {
        let basis = ViewBasis::new([0.0, 0.0, -1.0], None).unwrap();
        let grid = ImageGrid::new(11, 11, 1.0).unwrap();
        // The edges x = ±2 pass through the centres of columns 3 and 7, y = 4 through row 1's.
        let cov = grid.box_coverage(&basis, [2.0, 4.0, 1.0], 4);
        let at = |c: usize, r: usize| cov[r * 11 + c];
        assert_eq!(at(5, 5), 1.0);
        assert_eq!(at(0, 5), 0.0);
        assert_eq!(at(3, 5), 0.5);
        assert_eq!(at(7, 5), 0.5);
        assert_eq!(at(5, 1), 0.5);
        assert_eq!(at(5, 0), 0.0);
        let cube = ViewBasis::new([1.0, 1.0, 1.0], None).unwrap();
        let grid = ImageGrid::new(64, 64, 0.05).unwrap();
        let cov = grid.box_coverage(&cube, [0.5, 0.5, 0.5], 8);
        let area: f64 = cov.iter().map(|&c| c as f64).sum::<f64>() * 0.05 * 0.05;
        // A unit cube seen along a body diagonal: a regular hexagon of area √3.
        assert!((area - 3f64.sqrt()).abs() < 0.01, "{area}");
    }
}

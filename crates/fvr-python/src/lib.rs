//! The Python module `fvr`: numpy in, numpy out, the `fvr` library crate underneath.
//!
//! No logic of its own: every function maps Python arguments onto the calls `fvr render`
//! makes (`crates/fvr-cli/src/render.rs`, `run_render`) — [`fvr::open_with`],
//! [`fvr::Spectra::obtain`], [`fvr::render_views`], [`fvr::write_frames`] — so an image from
//! Python equals the CLI's for the same settings, bit for bit. The GIL is released around
//! the transform and every render (rayon's threads do the work).
//!
//! Errors: bad arguments raise `ValueError`, files that cannot be read or written `OSError`
//! (`FileNotFoundError`, `PermissionError`), a damaged spectrum store `fvr.StoreError`, each
//! with the library's message.

use fvr::{Cache, Error, ModeKind, ResolvedMode, SpectraOptions, ViewBasis};
use fvr_store::StoreError as LibStoreError;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray2, PyArray3, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{
    PyException, PyFileNotFoundError, PyOSError, PyPermissionError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use std::path::PathBuf;
use std::sync::Mutex;

create_exception!(
    fvr,
    StoreError,
    PyException,
    "A spectrum store that fails its checks (bad magic, truncated, a brick whose checksum \
     fails): the message names the file and what failed."
);

/// The Python exception for a library error, with its message.
fn py_err(e: Error) -> PyErr {
    let msg = e.to_string();
    let io = |kind: std::io::ErrorKind| match kind {
        std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(msg.clone()),
        std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(msg.clone()),
        _ => PyOSError::new_err(msg.clone()),
    };
    match &e {
        Error::Volume(fvr_volume::VolumeError::Io { source, .. }) => io(source.kind()),
        Error::Store(s) => match s {
            LibStoreError::Io { source, .. } => io(source.kind()),
            LibStoreError::Volume(fvr_volume::VolumeError::Io { source, .. }) => io(source.kind()),
            LibStoreError::Invalid(_)
            | LibStoreError::Budget { .. }
            | LibStoreError::Bands(_)
            | LibStoreError::Volume(_) => PyValueError::new_err(msg),
            _ => StoreError::new_err(msg),
        },
        Error::Exr(fvr_exr::ExrError::Io { source, .. }) => io(source.kind()),
        _ => PyValueError::new_err(msg),
    }
}

trait OrPy<T> {
    fn py(self) -> PyResult<T>;
}

impl<T, E: Into<Error>> OrPy<T> for Result<T, E> {
    fn py(self) -> PyResult<T> {
        self.map_err(|e| py_err(e.into()))
    }
}

fn value_err<T>(m: impl Into<String>) -> PyResult<T> {
    Err(PyValueError::new_err(m.into()))
}

/// Parses a CLI-style value (`"es:7"`, `"balanced"`, `"gaussian:1.5"`) for the argument `arg`.
fn parse<T: std::str::FromStr>(arg: &str, text: &str) -> PyResult<T>
where
    T::Err: std::fmt::Display,
{
    text.parse::<T>()
        .map_err(|e| PyValueError::new_err(format!("{arg}={text:?}: {e}")))
}

fn vec3(arg: &str, v: &Bound<'_, PyAny>) -> PyResult<[f64; 3]> {
    let x: Vec<f64> = v
        .extract()
        .map_err(|_| PyValueError::new_err(format!("{arg}: expected three numbers")))?;
    match x.as_slice() {
        [a, b, c] => Ok([*a, *b, *c]),
        _ => value_err(format!("{arg}: expected three numbers, got {}", x.len())),
    }
}

/// A byte count: an int, or a size such as "4GiB" (as `--memory`).
fn size_bytes(arg: &str, v: &Bound<'_, PyAny>) -> PyResult<u64> {
    if let Ok(n) = v.extract::<u64>() {
        return Ok(n);
    }
    let s: String = v.extract().map_err(|_| {
        PyValueError::new_err(format!(
            "{arg}: expected bytes (an int) or a size such as \"4GiB\""
        ))
    })?;
    fvr_store::parse_size(&s).map_err(|e| PyValueError::new_err(format!("{arg}: {e}")))
}

fn path_of(v: &Bound<'_, PyAny>) -> PyResult<PathBuf> {
    v.extract::<PathBuf>()
}

// ---------------------------------------------------------------------------------------
// Inputs

/// An input as `fvr.open` found it: a volume in memory (then it is an `fvr.Volume`), a
/// `.fvol` volume store (streamed; its samples are not loaded) or a `.fvrs` spectrum store.
#[pyclass(subclass, frozen, module = "fvr")]
pub struct Input {
    inner: fvr::Input,
}

#[pymethods]
impl Input {
    /// "volume", "fvol" or "store".
    #[getter]
    fn kind(&self) -> &'static str {
        match &self.inner {
            fvr::Input::Volume { .. } => "volume",
            fvr::Input::Fvol { .. } => "fvol",
            fvr::Input::Store { .. } => "store",
        }
    }

    /// Voxels per axis as (nx, ny, nz) in fvr's LPS frame (x fastest; the numpy shape is
    /// (nz, ny, nx)).
    #[getter]
    fn dims(&self) -> (usize, usize, usize) {
        let d = self.inner.dims();
        (d[0], d[1], d[2])
    }

    /// Voxel spacing (sx, sy, sz) in world units (millimetres for medical data).
    #[getter]
    fn spacing(&self) -> (f64, f64, f64) {
        let s = self.inner.spacing();
        (s[0], s[1], s[2])
    }

    /// The file it came from (None for an array).
    #[getter]
    fn path(&self) -> Option<PathBuf> {
        self.inner.path().map(|p| p.to_path_buf())
    }

    /// What the reader noticed and read through (the warnings `fvr info` lists).
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings().to_vec()
    }

    /// What was done to the values on reading, and why (CT in HU converted, ...).
    #[getter]
    fn notes(&self) -> Vec<String> {
        self.inner.notes().to_vec()
    }

    /// The samples as a float32 array of shape (nz, ny, nx) in the LPS frame (a copy); None
    /// for a `.fvol` (streamed) or a spectrum store.
    fn array<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray3<f32>>>> {
        let Some(v) = self.inner.volume() else {
            return Ok(None);
        };
        let d = v.dims();
        let a = Array3::from_shape_vec((d[2], d[1], d[0]), v.data().to_vec())
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Some(a.into_pyarray(py)))
    }

    /// Whether the volume reads a numpy array's buffer without a copy (see `fvr.Volume`).
    #[getter]
    fn shares_array(&self) -> bool {
        self.inner.volume().is_some_and(|v| v.is_shared())
    }

    fn __repr__(&self) -> String {
        let d = self.inner.dims();
        let s = self.inner.spacing();
        format!(
            "<fvr.{} {} {}x{}x{} spacing {:?}{}>",
            if matches!(self.inner, fvr::Input::Volume { .. }) {
                "Volume"
            } else {
                "Input"
            },
            self.kind(),
            d[0],
            d[1],
            d[2],
            s,
            self.inner
                .path()
                .map(|p| format!(" from {}", p.display()))
                .unwrap_or_default()
        )
    }
}

/// A volume in memory, in fvr's LPS frame.
///
/// `Volume(array, spacing, direction=None, origin=None)`: `array` is indexed
/// `array[k, j, i]` — numpy's (z, y, x), the order of SimpleITK's `GetArrayFromImage` — so
/// that its last axis (x, index i) varies fastest in memory, as in fvr's volume layout and in
/// NRRD, NIfTI and MetaImage files. `spacing` is (sx, sy, sz), in the order of i, j, k.
/// `direction` (SimpleITK's `GetDirection()`: nine numbers row-major, or a 3×3 array) has
/// as column c the LPS direction of index axis c; None is the identity (i toward the
/// patient's Left, j Posterior, k Superior). A volume whose axes are flipped or permuted
/// against LPS is reordered into it, an oblique one resampled onto an LPS grid, exactly as
/// the file readers do. `origin` (the LPS position of voxel (0, 0, 0)) is checked and
/// recorded but places nothing: fvr centres every volume on the origin.
///
/// The samples are used as they are (no Hounsfield conversion; `fvr.open` applies the CLI's
/// value rules to files). A C-contiguous, aligned float32 array with the identity (or no)
/// direction is not copied: the volume reads the array's own buffer and keeps a reference to
/// it, so do not write to the array while fvr uses the volume (`Volume.shares_array` says
/// whether it does). Any other dtype, layout or direction is converted in one copy (flipped
/// or permuted axes are reordered, oblique ones resampled). NaN or ±Inf samples are refused.
#[pyclass(extends = Input, frozen, module = "fvr")]
pub struct Volume;

/// The samples of a C-contiguous, aligned float32 numpy array, shared with the library's
/// volume without a copy: the reference keeps the array, and so its buffer, alive.
struct NumpySamples {
    ptr: *const f32,
    len: usize,
    _array: Py<PyArray3<f32>>,
}

// SAFETY: the buffer `ptr` points into stays allocated while `_array` references its array
// (numpy frees or reallocates a buffer only when no other reference exists), and fvr only
// reads it. Python code writing the array while fvr uses it changes what fvr reads, as with
// any array shared without a copy (`fvr.Volume`'s docs say so).
unsafe impl Send for NumpySamples {}
// SAFETY: as above: shared reads only.
unsafe impl Sync for NumpySamples {}

impl fvr_core::SharedSamples for NumpySamples {
    fn samples(&self) -> &[f32] {
        // SAFETY: `len` aligned f32 values at `ptr`, alive as long as `self` (see above).
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }
}

#[pymethods]
impl Volume {
    #[new]
    #[pyo3(signature = (array, spacing, direction=None, origin=None))]
    fn new(
        py: Python<'_>,
        array: &Bound<'_, PyAny>,
        spacing: &Bound<'_, PyAny>,
        direction: Option<&Bound<'_, PyAny>>,
        origin: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyClassInitializer<Self>> {
        let spacing = vec3("spacing", spacing)?;
        let direction = match direction {
            None => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            Some(d) => {
                let np = py.import("numpy")?;
                let flat: Vec<f64> = np
                    .call_method1("asarray", (d, "float64"))?
                    .call_method0("ravel")?
                    .call_method0("tolist")?
                    .extract()?;
                if flat.len() != 9 {
                    return value_err(format!(
                        "direction: expected a 3x3 matrix (or nine numbers), got {} numbers",
                        flat.len()
                    ));
                }
                std::array::from_fn(|r| std::array::from_fn(|c| flat[3 * r + c]))
            }
        };
        let origin = origin.map(|o| vec3("origin", o)).transpose()?;
        // One copy into the library's volume: straight from a C-contiguous float32 array,
        // else converted element by element in the same pass.
        let arr: PyReadonlyArray3<'_, f32> = match array.extract() {
            Ok(a) => a,
            Err(_) => {
                let np = py.import("numpy")?;
                let a = np.call_method1("asarray", (array, "float32"))?;
                a.extract().map_err(|_| {
                    PyValueError::new_err(format!(
                        "array: expected a 3-D array of numbers indexed [z, y, x], got shape {}",
                        a.getattr("shape").map_or("?".into(), |s| s.to_string())
                    ))
                })?
            }
        };
        let shape = arr.shape();
        let dims = [shape[2], shape[1], shape[0]];
        let shared = match arr.as_slice() {
            Ok(s) if arr.is_c_contiguous() && s.as_ptr().align_offset(4) == 0 => {
                Some(std::sync::Arc::new(NumpySamples {
                    ptr: s.as_ptr(),
                    len: s.len(),
                    _array: arr.as_unbound().clone_ref(py),
                })
                    as std::sync::Arc<dyn fvr_core::SharedSamples>)
            }
            _ => None,
        };
        // Iterated in logical (z, y, x) order whatever the strides.
        let copied: Option<Vec<f32>> = shared
            .is_none()
            .then(|| arr.as_array().iter().copied().collect());
        drop(arr);
        let volume = py
            .detach(|| -> Result<fvr::Volume, fvr_volume::VolumeError> {
                let file = PathBuf::from("<numpy array>");
                // Column c of index_to_world is the world step of index axis c.
                let index_to_world =
                    std::array::from_fn(|r| std::array::from_fn(|c| direction[r][c] * spacing[c]));
                let mut scan = fvr_volume::Scan {
                    volume: match (shared, copied) {
                        (Some(shared), _) => fvr::Volume::from_shared(dims, spacing, shared),
                        (None, data) => fvr::Volume::new(dims, spacing, data.unwrap_or_default()),
                    }
                    .map_err(|e| fvr_volume::VolumeError::format(&file, e.to_string()))?,
                    scalar_type: fvr_volume::ScalarType::F32,
                    type_name: "float32".into(),
                    index_to_world,
                    origin: origin.unwrap_or([0.0; 3]),
                    space: fvr_volume::Space::LPS,
                    files: vec![file],
                    reader: "numpy",
                    fields: Vec::new(),
                    warnings: Vec::new(),
                    non_finite: None,
                };
                if let Some(o) = origin {
                    if o.iter().any(|v| !v.is_finite()) {
                        return Err(fvr_volume::VolumeError::Invalid(format!(
                            "origin must be finite, got {o:?}"
                        )));
                    }
                }
                scan.apply_non_finite(fvr_volume::NonFiniteVoxels::Refuse)?;
                scan.into_lps_resampled()
            })
            .py()?;
        Ok(PyClassInitializer::from(Input {
            inner: fvr::Input::from_volume(volume),
        })
        .add_subclass(Volume))
    }
}

/// Opens any input fvr reads: NRRD (.nrrd, .nhdr), NIfTI-1 (.nii, .nii.gz, .hdr/.img),
/// MetaImage (.mha, .mhd), a DICOM series (a folder, or a .dcm file), a .fvol volume store
/// (streamed) or a .fvrs spectrum store; oriented into LPS, CT in Hounsfield units converted
/// by default. The keywords are the CLI's read flags: `hu` ("auto", "on", "off"), `window`
/// (min, max), `rescale` (slope, intercept), `nan_as`, `allow_external_data`. A volume is
/// returned as an `fvr.Volume`.
#[pyfunction]
#[pyo3(signature = (path, *, hu="auto", window=None, rescale=None, nan_as=None, allow_external_data=false))]
fn open(
    py: Python<'_>,
    path: &Bound<'_, PyAny>,
    hu: &str,
    window: Option<(f32, f32)>,
    rescale: Option<(f64, f64)>,
    nan_as: Option<f32>,
    allow_external_data: bool,
) -> PyResult<Py<PyAny>> {
    let path = path_of(path)?;
    let opts = fvr::OpenOptions {
        volume: fvr_volume::OpenOptions {
            non_finite: match nan_as {
                Some(v) => fvr_volume::NonFiniteVoxels::Replace(v),
                None => fvr_volume::NonFiniteVoxels::Refuse,
            },
            allow_external_data,
            ..Default::default()
        },
        values: fvr::ValueOptions {
            window,
            rescale,
            hu: parse("hu", hu)?,
        },
        ..Default::default()
    };
    let input = py.detach(|| fvr::open_with(&path, &opts));
    let input = match input {
        Ok(i) => i,
        // The library says so as a refusal; Python says so as the OSError it is.
        Err(e) if !path.exists() => return Err(PyFileNotFoundError::new_err(e.to_string())),
        Err(e) => return Err(py_err(e)),
    };
    let volume = matches!(input, fvr::Input::Volume { .. });
    let init = PyClassInitializer::from(Input { inner: input });
    Ok(if volume {
        Bound::new(py, init.add_subclass(Volume))?
            .into_any()
            .unbind()
    } else {
        Bound::new(py, init)?.into_any().unbind()
    })
}

// ---------------------------------------------------------------------------------------
// Views

/// A view: the direction the rays travel and the up hint (formats/geometry.md). `View(dir,
/// up=None)`, or `View(name)` for a named view ("ap", "pa", "lat-left", "lat-right",
/// "axial", "axial-superior").
#[pyclass(frozen, module = "fvr")]
#[derive(Clone, Copy)]
pub struct View {
    basis: ViewBasis,
}

#[pymethods]
impl View {
    #[new]
    #[pyo3(signature = (dir, up=None))]
    fn new(dir: &Bound<'_, PyAny>, up: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        Ok(View {
            basis: basis_of(dir, up)?,
        })
    }

    /// The unit direction the rays travel.
    #[getter]
    fn forward(&self) -> [f64; 3] {
        self.basis.forward
    }
    /// The image's right.
    #[getter]
    fn right(&self) -> [f64; 3] {
        self.basis.right
    }
    /// The image's up (row 0 is the top, the largest u).
    #[getter]
    fn up(&self) -> [f64; 3] {
        self.basis.up
    }

    fn __repr__(&self) -> String {
        format!(
            "fvr.View(dir={:?}, up={:?})",
            self.basis.forward, self.basis.up_hint
        )
    }
}

/// A view from `dir` (a View, a named view, or three numbers) and `up`.
fn basis_of(dir: &Bound<'_, PyAny>, up: Option<&Bound<'_, PyAny>>) -> PyResult<ViewBasis> {
    if let Ok(v) = dir.cast::<View>() {
        if up.is_some() {
            return value_err("up: a View has its up already");
        }
        return Ok(v.get().basis);
    }
    if let Ok(name) = dir.extract::<String>() {
        if up.is_some() {
            return value_err(format!("up: the named view {name:?} sets its own up"));
        }
        return Ok(parse::<fvr::NamedView>("dir", &name)?.basis());
    }
    let d = vec3("dir", dir)?;
    let u = up.map(|u| vec3("up", u)).transpose()?;
    ViewBasis::new(d, u).py()
}

/// One view of a list: a View, a named view, three numbers (a direction) or a pair
/// (dir, up).
fn view_item(item: &Bound<'_, PyAny>) -> PyResult<ViewBasis> {
    if item.cast::<View>().is_ok() || item.extract::<String>().is_ok() {
        return basis_of(item, None);
    }
    if let Ok(t) = item.extract::<(Bound<'_, PyAny>, Bound<'_, PyAny>)>() {
        if t.0.extract::<f64>().is_err() {
            return basis_of(&t.0, Some(&t.1));
        }
    }
    basis_of(item, None)
}

/// `n` views circling `axis` (also their up hint) at `elevation` degrees, frame 0 the
/// anterior–posterior view for the default axis +z: the CLI's `--turntable N --axis
/// --elevation`.
#[pyfunction]
#[pyo3(signature = (n, axis=None, elevation=0.0))]
fn turntable(n: usize, axis: Option<&Bound<'_, PyAny>>, elevation: f64) -> PyResult<Vec<View>> {
    if n == 0 || n > 100_000 {
        return value_err(format!("n must be in 1..=100000, got {n}"));
    }
    let axis = axis
        .map(|a| vec3("axis", a))
        .transpose()?
        .unwrap_or([0.0, 0.0, 1.0]);
    Ok(fvr::turntable(n, axis, elevation)
        .py()?
        .into_iter()
        .map(|basis| View { basis })
        .collect())
}

// ---------------------------------------------------------------------------------------
// Modes

/// Mode parameters as the CLI's `--k`, `--lmax`, `--tolerance`, `--light`, `--depth-cue`,
/// `--gradient`, `--voxel-model`, `--sh-window` (the library's [`fvr::ModeParams`]); None:
/// not given.
#[derive(Clone, Copy, Default)]
struct ModeParams(fvr::ModeParams);

impl ModeParams {
    #[allow(clippy::too_many_arguments)]
    fn from_py(
        k: Option<u32>,
        lmax: Option<usize>,
        tolerance: Option<f64>,
        light: Option<&Bound<'_, PyAny>>,
        depth_cue: Option<(f64, f64)>,
        gradient: Option<&str>,
        voxel_model: Option<&str>,
        sh_window: Option<&str>,
    ) -> PyResult<Self> {
        if lmax.is_some() && tolerance.is_some() {
            return value_err("give lmax or tolerance, not both");
        }
        Ok(ModeParams(fvr::ModeParams {
            k,
            lmax,
            tolerance,
            light: light.map(|l| vec3("light", l)).transpose()?,
            depth_cue,
            gradient: gradient.map(|g| parse("gradient", g)).transpose()?,
            voxel_model: voxel_model.map(|v| parse("voxel_model", v)).transpose()?,
            sh_window: sh_window.map(|w| parse("sh_window", w)).transpose()?,
        }))
    }

    /// These parameters, those not given taken from `base`.
    fn over(&self, base: &ModeParams) -> ModeParams {
        ModeParams(self.0.over(&base.0))
    }

    /// The resolved modes `names` (at least one, none twice), after refusing a keyword given
    /// here that none of them reads: the library's [`fvr::ModeParams::requests`], as the CLI
    /// builds its modes.
    fn resolve(&self, names: &[String]) -> PyResult<Vec<ResolvedMode>> {
        let kinds = mode_kinds(names)?;
        let requests = self
            .0
            .requests(&kinds, fvr::ParamStyle::Keyword, false)
            .py()?;
        requests.iter().map(|r| r.resolve().py()).collect()
    }
}

fn mode_kinds(names: &[String]) -> PyResult<Vec<ModeKind>> {
    names.iter().map(|n| mode_kind(n)).collect()
}

fn mode_kind(name: &str) -> PyResult<ModeKind> {
    match name {
        "xray" => Ok(ModeKind::Xray),
        "contour" => Ok(ModeKind::Contour),
        "shaded" => Ok(ModeKind::Shaded),
        _ => value_err(format!(
            "mode={name:?}: expected \"xray\", \"contour\" or \"shaded\""
        )),
    }
}

fn mode_names(modes: &Bound<'_, PyAny>) -> PyResult<Vec<String>> {
    if let Ok(s) = modes.extract::<String>() {
        return Ok(s.split(',').map(|m| m.trim().to_string()).collect());
    }
    modes
        .extract::<Vec<String>>()
        .map_err(|_| PyValueError::new_err("modes: expected a name or a list of names"))
}

// ---------------------------------------------------------------------------------------
// Spectra

/// Spectra ready to render from (`fvr.prepare`, `fvr.open_store`): in memory, or a store
/// read whole or through a brick cache.
#[pyclass(frozen, module = "fvr")]
pub struct Spectra {
    input: Py<Input>,
    spectra: Mutex<fvr::Spectra>,
    /// The mode parameters given to prepare: the defaults of every render.
    params: ModeParams,
}

/// A rendered view with its header: `image` (float32 (H, W), row 0 at the top) and
/// `attributes` (the EXR header attributes `formats/exr.md` lists); `write` writes the EXR
/// the CLI writes.
#[pyclass(frozen, module = "fvr")]
pub struct Frame {
    frame: fvr::Frame,
    provenance: fvr::Provenance,
}

fn image_array<'py>(py: Python<'py>, img: &fvr::Image) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let a = Array2::from_shape_vec((img.height, img.width), img.data.clone())
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

fn attr_value(py: Python<'_>, v: &fvr_exr::AttrValue) -> PyResult<Py<PyAny>> {
    use fvr_exr::AttrValue as A;
    Ok(match v {
        A::I32(x) => x.into_pyobject(py)?.into_any().unbind(),
        A::F32(x) => (*x as f64).into_pyobject(py)?.into_any().unbind(),
        A::F64(x) => x.into_pyobject(py)?.into_any().unbind(),
        A::Text(s) => s.into_pyobject(py)?.into_any().unbind(),
        A::V2I(x) => PyTuple::new(py, x)?.into_any().unbind(),
        A::V3I(x) => PyTuple::new(py, x)?.into_any().unbind(),
        A::V2F(x) => PyTuple::new(py, x.map(f64::from))?.into_any().unbind(),
        A::V3F(x) => PyTuple::new(py, x.map(f64::from))?.into_any().unbind(),
        A::M33F(x) => PyTuple::new(py, x.map(f64::from))?.into_any().unbind(),
        A::M44F(x) => PyTuple::new(py, x.map(f64::from))?.into_any().unbind(),
    })
}

#[pymethods]
impl Frame {
    /// The image, float32 (H, W), row 0 at the top.
    #[getter]
    fn image<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        image_array(py, &self.frame.image)
    }

    /// The header attributes `write` writes, as Python values: the view's (`fvrMode`,
    /// `fvrDir`, ...) and its provenance (`fvrInput`, `fvrStore`, `fvrCombinedBands`, ...).
    #[getter]
    fn attributes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let mut attributes = self.frame.attributes.to_exr();
        attributes.extend(self.provenance.to_exr());
        for (k, v) in attributes {
            d.set_item(k, attr_value(py, &v)?)?;
        }
        Ok(d)
    }

    /// Writes the EXR `fvr render` writes for this view (one float32 channel `Y`, the camera
    /// attributes and the provenance), and a PNG preview if `png` is given. `compression`,
    /// `alpha` and `data_window` are the CLI's `--exr-compression`, `--alpha`,
    /// `--data-window`.
    #[pyo3(signature = (path, png=None, compression="zip", alpha=false, data_window="full"))]
    fn write(
        &self,
        py: Python<'_>,
        path: &Bound<'_, PyAny>,
        png: Option<&Bound<'_, PyAny>>,
        compression: &str,
        alpha: bool,
        data_window: &str,
    ) -> PyResult<()> {
        let path = path_of(path)?;
        let png = png.map(path_of).transpose()?;
        let options = fvr::ExrOptions {
            compression: parse("compression", compression)?,
            alpha,
            data_window: parse("data_window", data_window)?,
            provenance: self.provenance.clone(),
        };
        let frame = &self.frame;
        py.detach(|| {
            let mut preview = fvr::SequencePreview::default();
            fvr::write_frames(
                std::slice::from_ref(frame),
                &path,
                png.as_deref(),
                &mut preview,
                &options,
            )
        })
        .py()
    }

    fn __repr__(&self) -> String {
        let i = &self.frame.image;
        format!(
            "<fvr.Frame {} {}x{} dir {:?}>",
            self.frame.attributes.mode.name(),
            i.width,
            i.height,
            self.frame.attributes.basis.forward
        )
    }
}

/// The image size argument: an int (square) or (W, H).
fn image_size(size: Option<&Bound<'_, PyAny>>) -> PyResult<Option<fvr::ImageSize>> {
    let Some(s) = size else { return Ok(None) };
    if let Ok(n) = s.extract::<usize>() {
        return Ok(Some(fvr::ImageSize {
            width: n,
            height: n,
        }));
    }
    if let Ok((w, h)) = s.extract::<(usize, usize)>() {
        return Ok(Some(fvr::ImageSize {
            width: w,
            height: h,
        }));
    }
    if let Ok(t) = s.extract::<String>() {
        return parse("size", &t).map(Some);
    }
    value_err("size: expected an int (square) or a pair (W, H)")
}

/// How to render: views, mode, grid and batch memory.
struct Job {
    views: Vec<ViewBasis>,
    mode: ResolvedMode,
    size: Option<fvr::ImageSize>,
    pixel: Option<f64>,
    batch_memory: u64,
    sequence: bool,
}

impl Spectra {
    /// Renders `job` with the GIL released, as `run_render` does: the grid for the spectra's
    /// volume, the spectra checked to serve the mode, a damaged cached store healed.
    fn frames(&self, py: Python<'_>, job: Job) -> PyResult<Vec<fvr::Frame>> {
        let input = &self.input.get().inner;
        let lock = &self.spectra;
        let (frames, quarantined) = py
            .detach(|| -> fvr::Result<_> {
                let mut spectra = lock.lock().unwrap_or_else(|p| p.into_inner());
                let grid = fvr::image_grid(
                    spectra.meta().dims,
                    spectra.meta().spacing,
                    job.size,
                    job.pixel,
                )?;
                if job.views.is_empty() {
                    return Ok((Vec::new(), Vec::new()));
                }
                if let Err(e) =
                    spectra.check_serves_all(std::slice::from_ref(&job.mode), &job.views)
                {
                    return Err(match input.path() {
                        Some(p) => Error::Invalid(format!("{}: {e}", p.display())),
                        None => e,
                    });
                }
                let before = spectra.quarantined().len();
                let mut frames = Vec::with_capacity(job.views.len());
                spectra.render_healing(
                    input,
                    |_| {},
                    |s| {
                        frames.clear();
                        fvr::render_views(
                            s,
                            &job.mode,
                            &job.views,
                            &grid,
                            job.batch_memory,
                            job.sequence,
                            |f| {
                                frames.push(f);
                                Ok(true)
                            },
                        )
                    },
                )?;
                let q: Vec<String> = spectra.quarantined()[before..]
                    .iter()
                    .map(|q| q.to_string())
                    .collect();
                Ok((frames, q))
            })
            .py()?;
        warn_quarantined(py, &quarantined)?;
        Ok(frames)
    }

    fn provenance(&self) -> fvr::Provenance {
        let input = &self.input.get().inner;
        let spectra = self.spectra.lock().unwrap_or_else(|p| p.into_inner());
        let mut p = spectra.provenance();
        p.input = input.path().map(|p| p.display().to_string());
        p.value_ops = input.value_provenance();
        p
    }

    #[allow(clippy::too_many_arguments)]
    fn job(
        &self,
        views: Vec<ViewBasis>,
        sequence: bool,
        size: Option<&Bound<'_, PyAny>>,
        pixel: Option<f64>,
        mode: &str,
        params: ModeParams,
        batch_memory: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Job> {
        // The call's own keywords are checked against its mode; the session's (prepare's)
        // fill in what the call did not give.
        let names = [mode.to_string()];
        params.resolve(&names)?;
        // One resolved mode per name.
        let mode = params.over(&self.params).resolve(&names)?.remove(0);
        Ok(Job {
            views,
            mode,
            size: image_size(size)?,
            pixel,
            batch_memory: batch_memory
                .map(|b| size_bytes("batch_memory", b))
                .transpose()?
                .unwrap_or(fvr::DEFAULT_BATCH_MEMORY),
            sequence,
        })
    }
}

/// Python warnings for cached stores that failed their checks and were prepared again.
fn warn_quarantined(py: Python<'_>, quarantined: &[String]) -> PyResult<()> {
    for q in quarantined {
        let w = py.get_type::<pyo3::exceptions::PyUserWarning>();
        PyErr::warn(py, &w, &std::ffi::CString::new(q.as_str())?, 1)?;
    }
    Ok(())
}

fn views_of(views: &Bound<'_, PyAny>) -> PyResult<Vec<ViewBasis>> {
    if views.extract::<String>().is_ok() || views.cast::<View>().is_ok() {
        return Err(PyTypeError::new_err(
            "views: expected a sequence of views (use render for one view)",
        ));
    }
    let mut out = Vec::new();
    for item in views.try_iter()? {
        out.push(view_item(&item?)?);
    }
    Ok(out)
}

#[pymethods]
impl Spectra {
    /// Renders one view: float32 array (H, W), row 0 at the top (formats/geometry.md).
    ///
    /// `dir`: three numbers (the direction the rays travel), a named view ("ap", ...) or an
    /// `fvr.View`; `up` the up hint (default +y). `size` an int (square) or (W, H), `pixel`
    /// in world units: the CLI's defaults (the whole volume in every view; the smallest
    /// spacing). `mode` "xray", "contour" or "shaded"; the other keywords are the CLI's mode
    /// flags, each defaulting to what was given to `prepare`, else the CLI's default.
    #[pyo3(signature = (dir=None, up=None, size=None, pixel=None, mode="xray", *, k=None, lmax=None, tolerance=None, light=None, depth_cue=None, gradient=None, voxel_model=None, sh_window=None))]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        dir: Option<&Bound<'py, PyAny>>,
        up: Option<&Bound<'py, PyAny>>,
        size: Option<&Bound<'py, PyAny>>,
        pixel: Option<f64>,
        mode: &str,
        k: Option<u32>,
        lmax: Option<usize>,
        tolerance: Option<f64>,
        light: Option<&Bound<'py, PyAny>>,
        depth_cue: Option<(f64, f64)>,
        gradient: Option<&str>,
        voxel_model: Option<&str>,
        sh_window: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let frame = self.render_frame(
            py,
            dir,
            up,
            size,
            pixel,
            mode,
            k,
            lmax,
            tolerance,
            light,
            depth_cue,
            gradient,
            voxel_model,
            sh_window,
        )?;
        let img = frame.frame.image;
        Array2::from_shape_vec((img.height, img.width), img.data)
            .map(|a| a.into_pyarray(py))
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// `render`, returning an `fvr.Frame` (the image with its header; `Frame.write` writes
    /// the EXR `fvr render` writes).
    #[pyo3(signature = (dir=None, up=None, size=None, pixel=None, mode="xray", *, k=None, lmax=None, tolerance=None, light=None, depth_cue=None, gradient=None, voxel_model=None, sh_window=None))]
    #[allow(clippy::too_many_arguments)]
    fn render_frame<'py>(
        &self,
        py: Python<'py>,
        dir: Option<&Bound<'py, PyAny>>,
        up: Option<&Bound<'py, PyAny>>,
        size: Option<&Bound<'py, PyAny>>,
        pixel: Option<f64>,
        mode: &str,
        k: Option<u32>,
        lmax: Option<usize>,
        tolerance: Option<f64>,
        light: Option<&Bound<'py, PyAny>>,
        depth_cue: Option<(f64, f64)>,
        gradient: Option<&str>,
        voxel_model: Option<&str>,
        sh_window: Option<&str>,
    ) -> PyResult<Frame> {
        let basis = match dir {
            Some(d) => basis_of(d, up)?,
            // The CLI's default view, --dir 0,0,-1.
            None => {
                ViewBasis::new([0.0, 0.0, -1.0], up.map(|u| vec3("up", u)).transpose()?).py()?
            }
        };
        let params = ModeParams::from_py(
            k,
            lmax,
            tolerance,
            light,
            depth_cue,
            gradient,
            voxel_model,
            sh_window,
        )?;
        let job = self.job(vec![basis], false, size, pixel, mode, params, None)?;
        let mut frames = self.frames(py, job)?;
        Ok(Frame {
            frame: frames.remove(0),
            provenance: self.provenance(),
        })
    }

    /// Renders many views: float32 array (N, H, W), in batches of one pass over a store read
    /// through its brick cache (`batch_memory` bytes of planned samples per batch, as
    /// `--batch-memory`), with the GIL released. Each view is an `fvr.View`, a named view,
    /// three numbers or a pair (dir, up); `fvr.turntable(n)` gives the CLI's turntables.
    /// The other keywords as `render`.
    #[pyo3(signature = (views, size=None, pixel=None, mode="xray", *, batch_memory=None, k=None, lmax=None, tolerance=None, light=None, depth_cue=None, gradient=None, voxel_model=None, sh_window=None))]
    #[allow(clippy::too_many_arguments)]
    fn render_views<'py>(
        &self,
        py: Python<'py>,
        views: &Bound<'py, PyAny>,
        size: Option<&Bound<'py, PyAny>>,
        pixel: Option<f64>,
        mode: &str,
        batch_memory: Option<&Bound<'py, PyAny>>,
        k: Option<u32>,
        lmax: Option<usize>,
        tolerance: Option<f64>,
        light: Option<&Bound<'py, PyAny>>,
        depth_cue: Option<(f64, f64)>,
        gradient: Option<&str>,
        voxel_model: Option<&str>,
        sh_window: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let views = views_of(views)?;
        if views.is_empty() {
            return value_err("views: give at least one view");
        }
        let params = ModeParams::from_py(
            k,
            lmax,
            tolerance,
            light,
            depth_cue,
            gradient,
            voxel_model,
            sh_window,
        )?;
        let job = self.job(views, true, size, pixel, mode, params, batch_memory)?;
        let frames = self.frames(py, job)?;
        let (h, w) = (frames[0].image.height, frames[0].image.width);
        let n = frames.len();
        let data = py.detach(|| {
            let mut data = Vec::with_capacity(n * h * w);
            for f in &frames {
                data.extend_from_slice(&f.image.data);
            }
            data
        });
        Array3::from_shape_vec((n, h, w), data)
            .map(|a| a.into_pyarray(py))
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Voxels per axis (nx, ny, nz) of the volume the spectra were made from.
    #[getter]
    fn dims(&self) -> (usize, usize, usize) {
        let d = self
            .spectra
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .meta()
            .dims;
        (d[0], d[1], d[2])
    }

    /// Voxel spacing (sx, sy, sz).
    #[getter]
    fn spacing(&self) -> (f64, f64, f64) {
        let s = self
            .spectra
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .meta()
            .spacing;
        (s[0], s[1], s[2])
    }

    /// The bands held ("xray", "sh:2:0", ...).
    #[getter]
    fn bands(&self) -> Vec<String> {
        let s = self.spectra.lock().unwrap_or_else(|p| p.into_inner());
        s.meta().bands.iter().map(|b| b.to_string()).collect()
    }

    /// The interpolation kernel and the padding factor of the spectra.
    #[getter]
    fn kernel(&self) -> String {
        let s = self.spectra.lock().unwrap_or_else(|p| p.into_inner());
        s.meta().kernel.to_string()
    }

    #[getter]
    fn pad(&self) -> f64 {
        self.spectra
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .meta()
            .pad
    }

    /// The store file the spectra are read from (None: transformed in memory).
    #[getter]
    fn store(&self) -> Option<PathBuf> {
        let s = self.spectra.lock().unwrap_or_else(|p| p.into_inner());
        match s.origin() {
            fvr::Origin::Built => None,
            fvr::Origin::Opened(p) | fvr::Origin::Reused(p) => Some(p.clone()),
            fvr::Origin::Prepared(r) => Some(r.path.clone()),
        }
    }

    /// How they were obtained: "built" (in memory), "opened" (a store given), "reused" (a
    /// cached store, no FFT) or "prepared" (into the cache now).
    #[getter]
    fn origin(&self) -> &'static str {
        let s = self.spectra.lock().unwrap_or_else(|p| p.into_inner());
        match s.origin() {
            fvr::Origin::Built => "built",
            fvr::Origin::Opened(_) => "opened",
            fvr::Origin::Reused(_) => "reused",
            fvr::Origin::Prepared(_) => "prepared",
        }
    }

    /// Whether every sample is in memory (no brick cache).
    #[getter]
    fn in_memory(&self) -> bool {
        self.spectra
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .all_in_memory()
    }

    fn __repr__(&self) -> String {
        let s = self.spectra.lock().unwrap_or_else(|p| p.into_inner());
        let m = s.meta();
        format!(
            "<fvr.Spectra {}x{}x{}, {} band(s), kernel {} pad {}>",
            m.dims[0],
            m.dims[1],
            m.dims[2],
            m.band_count(),
            m.kernel,
            m.pad
        )
    }
}

/// The accuracy request of the CLI's `--quality`, `--max-error`, `--pad`, `--interp`.
fn accuracy(
    quality: Option<&str>,
    max_error: Option<f64>,
    pad: Option<f64>,
    interp: Option<&str>,
) -> PyResult<fvr::AccuracyRequest> {
    match (quality, max_error, pad.is_some() || interp.is_some()) {
        (Some(_), Some(_), _) => value_err("give quality or max_error, not both"),
        (Some(_), _, true) | (_, Some(_), true) => {
            value_err("quality and max_error choose the kernel and pad: give pad/interp alone")
        }
        (Some(q), None, false) => Ok(fvr::AccuracyRequest::Quality(parse("quality", q)?)),
        (None, Some(e), false) => Ok(fvr::AccuracyRequest::MaxError(e)),
        (None, None, _) => Ok(fvr::AccuracyRequest::Explicit {
            kernel: interp.map(|i| parse("interp", i)).transpose()?,
            pad,
        }),
    }
}

/// Obtains the spectra for `input` (an `fvr.Volume` or anything `fvr.open` returns) that
/// the modes need, as `fvr render` does: a cached store that serves them is reused, else one
/// is prepared into the cache (`cache=True`: `$FVR_CACHE`, else `~/.cache/fvr`; a path: a
/// cache in that folder), within `memory` bytes (an int or "4GiB"; default a quarter of RAM;
/// out of core when needed); `cache=False` transforms in memory for this handle only (as
/// `--no-cache`). `store="x.fvrs"` prepares the store into that file instead (as `fvr
/// prepare -o`; refused with `cache=False`) and renders from it. `views`: how many views will
/// be rendered, if known, as `fvr render` knows it (1 for a single view), or the views (e.g.
/// `fvr.turntable(72)`): a store is then read as the CLI reads it for them (for one view
/// lazily, decoding only the bricks its slice touches; else whole when it fits `memory`), and
/// views of one contour or shaded mode whose weights span few dimensions get the store of
/// just those combined bands, as `fvr render --turntable` prepares it (the handle then serves
/// those views only). A spectrum store given as `input` is used as it is (refused when it
/// cannot honour the request).
///
/// `modes`: "xray", "contour", "shaded" (a list, or comma-separated). `quality` ("draft",
/// "balanced", "exact") or `max_error` picks the fastest measured kernel and pad within the
/// bound; else `pad` and `interp` ("es:7", "cubic", ...). The mode keywords are the CLI's and
/// become the defaults of every render from the handle. The GIL is released while the
/// spectra are transformed.
#[pyfunction]
#[pyo3(signature = (input, modes=None, *, quality=None, max_error=None, pad=None, interp=None, memory=None, cache=None, store=None, views=None, k=None, lmax=None, tolerance=None, light=None, depth_cue=None, gradient=None, voxel_model=None, sh_window=None))]
#[allow(clippy::too_many_arguments)]
fn prepare(
    py: Python<'_>,
    input: &Bound<'_, PyAny>,
    modes: Option<&Bound<'_, PyAny>>,
    quality: Option<&str>,
    max_error: Option<f64>,
    pad: Option<f64>,
    interp: Option<&str>,
    memory: Option<&Bound<'_, PyAny>>,
    cache: Option<&Bound<'_, PyAny>>,
    store: Option<&Bound<'_, PyAny>>,
    views: Option<&Bound<'_, PyAny>>,
    k: Option<u32>,
    lmax: Option<usize>,
    tolerance: Option<f64>,
    light: Option<&Bound<'_, PyAny>>,
    depth_cue: Option<(f64, f64)>,
    gradient: Option<&str>,
    voxel_model: Option<&str>,
    sh_window: Option<&str>,
) -> PyResult<Spectra> {
    let input: Py<Input> = match input.cast::<Input>() {
        Ok(i) => i.clone().unbind(),
        Err(_) if input.extract::<PathBuf>().is_ok() => {
            return Err(PyTypeError::new_err(
                "input: expected an fvr.Volume or what fvr.open returns (call fvr.open(path) \
                 first)",
            ))
        }
        Err(_) => {
            return Err(PyTypeError::new_err(
                "input: expected an fvr.Volume or what fvr.open returns",
            ))
        }
    };
    let params = ModeParams::from_py(
        k,
        lmax,
        tolerance,
        light,
        depth_cue,
        gradient,
        voxel_model,
        sh_window,
    )?;
    let names = match modes {
        Some(m) => mode_names(m)?,
        None => vec!["xray".to_string()],
    };
    let is_store = matches!(input.get().inner, fvr::Input::Store { .. });
    // A store serves what it holds: it may be opened naming no mode, and then reads no mode
    // keyword either.
    let resolved = if names.is_empty() && is_store {
        fvr::refuse_unread_as(&[], &params.0.given(), fvr::ParamStyle::Keyword).py()?;
        Vec::new()
    } else {
        params.resolve(&names)?
    };
    let bands = fvr::bands_of(&resolved);
    let request = accuracy(quality, max_error, pad, interp)?;
    let memory = memory
        .map(|m| size_bytes("memory", m))
        .transpose()?
        .unwrap_or_else(fvr_store::default_memory);
    let cache = match cache {
        None => Cache::Default,
        Some(c) => match c.extract::<bool>() {
            Ok(true) => Cache::Default,
            Ok(false) => Cache::Off,
            Err(_) => Cache::Dir(path_of(c)?),
        },
    };
    let store = store.map(path_of).transpose()?;
    if is_store && (cache == Cache::Off || store.is_some()) {
        return value_err(
            "input is a spectrum store already, read as it is: cache=False and store= \
             apply to volumes",
        );
    }
    if cache == Cache::Off && store.is_some() {
        return value_err(
            "cache=False builds the spectra in memory, store= prepares them into a file: give \
             one of them",
        );
    }
    // A count of views, or the views (which may shape the store, as render's do).
    let (count, view_set) = match views {
        None => (None, None),
        Some(v) => match v.extract::<usize>() {
            Ok(n) => (Some(n), None),
            Err(_) => {
                let set = views_of(v)?;
                if set.is_empty() {
                    return value_err("views: give at least one view, or a count");
                }
                (Some(set.len()), Some(set))
            }
        },
    };
    let opts = SpectraOptions::for_request(request, params.0.gradient, memory, cache).py()?;
    let opts = match &view_set {
        Some(set) => opts.for_views(&input.get().inner, &resolved, set, false),
        None => SpectraOptions {
            views: count,
            ..opts
        },
    };
    let inner = &input.get().inner;
    let (spectra, stored_input, quarantined) = py
        .detach(|| -> fvr::Result<_> {
            // `fvr prepare -o FILE`, then the store as the input.
            let stored_input = match &store {
                None => None,
                Some(out) => {
                    let popts = opts.prepare_options(&bands, None);
                    let done = fvr::prepare(inner, &popts, &fvr::StoreTarget::File(out.clone()))?;
                    Some(fvr::open(&done.path)?)
                }
            };
            let from = stored_input.as_ref().unwrap_or(inner);
            let spectra = fvr::Spectra::obtain(from, &bands, &opts)?;
            let q: Vec<String> = spectra
                .quarantined()
                .iter()
                .map(|q| q.to_string())
                .collect();
            // The views given, else the CLI's default view.
            let default_view;
            let check = match &view_set {
                Some(set) => set.as_slice(),
                None => {
                    default_view = [ViewBasis::new([0.0, 0.0, -1.0], None)?];
                    &default_view[..]
                }
            };
            if let Err(e) = spectra.check_serves_all(&resolved, check) {
                return Err(match from.path() {
                    Some(p) => Error::Invalid(format!("{}: {e}", p.display())),
                    None => e,
                });
            }
            Ok((spectra, stored_input, q))
        })
        .py()?;
    warn_quarantined(py, &quarantined)?;
    let input = match stored_input {
        Some(i) => Py::new(py, Input { inner: i })?,
        None => input,
    };
    Ok(Spectra {
        input,
        spectra: Mutex::new(spectra),
        params,
    })
}

/// Opens a `.fvrs` spectrum store to render from (read whole when it fits in `memory`
/// bytes, else through a brick cache of that size; `views` as in `prepare`). A damaged store raises
/// `fvr.StoreError`; a file that is no store, `ValueError`.
#[pyfunction]
#[pyo3(signature = (path, *, memory=None, views=None))]
fn open_store(
    py: Python<'_>,
    path: &Bound<'_, PyAny>,
    memory: Option<&Bound<'_, PyAny>>,
    views: Option<&Bound<'_, PyAny>>,
) -> PyResult<Spectra> {
    let p = path_of(path)?;
    if !p.exists() {
        return Err(PyFileNotFoundError::new_err(format!(
            "{}: no such file or directory",
            p.display()
        )));
    }
    if p.is_file() && !fvr::is_spectrum_store(&p) {
        return Err(StoreError::new_err(format!(
            "{}: not an fvr spectrum store (no store magic at the start)",
            p.display()
        )));
    }
    let input = open(py, path, "auto", None, None, None, false)?;
    let input = input.bind(py);
    if input.cast::<Input>()?.get().kind() != "store" {
        return value_err(format!("{}: is not a spectrum store (.fvrs)", p.display()));
    }
    let memory: Option<Bound<'_, PyAny>> = memory.cloned();
    let no_modes = PyList::empty(py).into_any();
    prepare(
        py,
        input,
        Some(&no_modes),
        None,            // quality
        None,            // max_error
        None,            // pad
        None,            // interp
        memory.as_ref(), // memory
        None,            // cache
        None,            // store
        views,           // views
        None,            // k
        None,            // lmax
        None,            // tolerance
        None,            // light
        None,            // depth_cue
        None,            // gradient
        None,            // voxel_model
        None,            // sh_window
    )
}

// ---------------------------------------------------------------------------------------
// EXR output

fn attr_of(name: &str, v: &Bound<'_, PyAny>) -> PyResult<fvr_exr::AttrValue> {
    use fvr_exr::AttrValue as A;
    if v.extract::<bool>().is_ok() && v.is_instance_of::<pyo3::types::PyBool>() {
        return value_err(format!(
            "attributes[{name:?}]: a bool has no EXR type (give 0/1)"
        ));
    }
    if let Ok(s) = v.extract::<String>() {
        return Ok(A::Text(s));
    }
    if v.is_instance_of::<pyo3::types::PyInt>() {
        return v
            .extract::<i32>()
            .map(A::I32)
            .map_err(|_| PyValueError::new_err(format!("attributes[{name:?}]: beyond int32")));
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(A::F64(x));
    }
    if let Ok(ints) = v.extract::<Vec<i64>>() {
        let all_int = v
            .try_iter()?
            .all(|x| x.is_ok_and(|x| x.is_instance_of::<pyo3::types::PyInt>()));
        if all_int {
            let i: Vec<i32> = ints
                .iter()
                .map(|&x| i32::try_from(x))
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    PyValueError::new_err(format!("attributes[{name:?}]: beyond int32"))
                })?;
            match i.as_slice() {
                [a, b] => return Ok(A::V2I([*a, *b])),
                [a, b, c] => return Ok(A::V3I([*a, *b, *c])),
                _ => {}
            }
        }
    }
    if let Ok(f) = v.extract::<Vec<f64>>() {
        let f: Vec<f32> = f.iter().map(|&x| x as f32).collect();
        match f.len() {
            2 => return Ok(A::V2F([f[0], f[1]])),
            3 => return Ok(A::V3F([f[0], f[1], f[2]])),
            9 => return Ok(A::M33F(std::array::from_fn(|i| f[i]))),
            16 => return Ok(A::M44F(std::array::from_fn(|i| f[i]))),
            _ => {}
        }
    }
    value_err(format!(
        "attributes[{name:?}]: expected a str, int, float, or 2, 3, 9 or 16 numbers"
    ))
}

fn image_of(what: &str, a: &Bound<'_, PyAny>) -> PyResult<fvr::Image> {
    let np = a.py().import("numpy")?;
    let arr = np.call_method1("ascontiguousarray", (a, "float32"))?;
    let arr: numpy::PyReadonlyArray2<'_, f32> = arr.extract().map_err(|_| {
        PyValueError::new_err(format!(
            "{what}: expected a 2-D array (H, W), row 0 at the top"
        ))
    })?;
    let s = arr.shape();
    Ok(fvr::Image {
        width: s[1],
        height: s[0],
        data: arr.as_slice()?.to_vec(),
    })
}

/// Writes an EXR. `image_or_layers`: an `fvr.Frame` (the file `fvr render` writes), a list
/// of frames of one view (one layer `MODE.Y` each, as `--mode xray,contour`), a 2-D array
/// (H, W), row 0 at the top (one float32 channel `Y`), or a dict {layer name: array}
/// (channels `NAME.Y`). `attributes` (for arrays): header attributes {name: value}, a str
/// (string), int (int), float (double), or 2, 3, 9, 16 numbers (v2i/v2f, v3i/v3f, m33f,
/// m44f). Written atomically; `compression` as `--exr-compression`.
#[pyfunction]
#[pyo3(signature = (path, image_or_layers, attributes=None, *, compression="zip"))]
fn write_exr(
    py: Python<'_>,
    path: &Bound<'_, PyAny>,
    image_or_layers: &Bound<'_, PyAny>,
    attributes: Option<&Bound<'_, PyDict>>,
    compression: &str,
) -> PyResult<()> {
    let path = path_of(path)?;
    let compression: fvr::Compression = parse("compression", compression)?;
    let frames: Option<Vec<Py<Frame>>> = if let Ok(f) = image_or_layers.cast::<Frame>() {
        Some(vec![f.clone().unbind()])
    } else if image_or_layers.is_instance_of::<PyList>()
        || image_or_layers.is_instance_of::<PyTuple>()
    {
        Some(image_or_layers.extract().map_err(|_| {
            PyTypeError::new_err("image_or_layers: a list must hold fvr.Frame objects")
        })?)
    } else {
        None
    };
    if let Some(frames) = frames {
        if attributes.is_some() {
            return value_err("attributes: frames carry their own header");
        }
        let list: Vec<fvr::Frame> = frames.iter().map(|f| f.get().frame.clone()).collect();
        let Some(first) = frames.first() else {
            return value_err("image_or_layers: no frame to write");
        };
        let options = fvr::ExrOptions {
            compression,
            provenance: first.get().provenance.clone(),
            ..Default::default()
        };
        return py
            .detach(|| {
                fvr::write_frames(
                    &list,
                    &path,
                    None,
                    &mut fvr::SequencePreview::default(),
                    &options,
                )
            })
            .py();
    }
    let layers: Vec<(String, fvr::Image)> = match image_or_layers.cast::<PyDict>() {
        Ok(d) => {
            let mut v = Vec::new();
            for (k, a) in d.iter() {
                let name: String = k
                    .extract()
                    .map_err(|_| PyValueError::new_err("layers: names must be str"))?;
                if name.is_empty() {
                    return value_err("layers: a layer name must not be empty");
                }
                v.push((name.clone(), image_of(&format!("layers[{name:?}]"), &a)?));
            }
            if v.is_empty() {
                return value_err("layers: give at least one layer");
            }
            v
        }
        Err(_) => vec![(String::new(), image_of("image", image_or_layers)?)],
    };
    let mut attrs = Vec::new();
    if let Some(a) = attributes {
        for (k, v) in a.iter() {
            let name: String = k
                .extract()
                .map_err(|_| PyValueError::new_err("attributes: names must be str"))?;
            attrs.push((name.clone(), attr_of(&name, &v)?));
        }
    }
    py.detach(|| {
        let named: Vec<(&str, &fvr::Image)> = layers.iter().map(|(n, i)| (n.as_str(), i)).collect();
        let frame = fvr_exr::ExrFrame {
            layers: &named,
            alpha: None,
            data_window: None,
            camera: None,
            attrs: &attrs,
        };
        fvr_exr::write_exr_frame(&path, &frame, compression)
    })
    .py()
}

/// Fourier volume rendering with contour extraction: numpy in, numpy out.
///
/// ```python
/// import fvr
/// vol = fvr.open("scan.nrrd")                 # or fvr.Volume(array_zyx, spacing_xyz)
/// spectra = fvr.prepare(vol, modes="xray,contour", quality="balanced")
/// ap = spectra.render("ap")                   # float32 (H, W), row 0 at the top
/// turn = spectra.render_views(fvr.turntable(36), mode="contour")  # (36, H, W)
/// ```
#[pymodule]
#[pyo3(name = "fvr")]
fn fvr_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("StoreError", m.py().get_type::<StoreError>())?;
    m.add("DEFAULT_BATCH_MEMORY", fvr::DEFAULT_BATCH_MEMORY)?;
    m.add_class::<Input>()?;
    m.add_class::<Volume>()?;
    m.add_class::<View>()?;
    m.add_class::<Spectra>()?;
    m.add_class::<Frame>()?;
    m.add_function(wrap_pyfunction!(open, m)?)?;
    m.add_function(wrap_pyfunction!(open_store, m)?)?;
    m.add_function(wrap_pyfunction!(prepare, m)?)?;
    m.add_function(wrap_pyfunction!(turntable, m)?)?;
    m.add_function(wrap_pyfunction!(write_exr, m)?)?;
    Ok(())
}

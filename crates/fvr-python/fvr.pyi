"""Fourier volume rendering with contour extraction: numpy in, numpy out.

A thin binding of the `fvr` Rust library (crates/fvr): the same calls as the `fvr` command
line, so the same settings give the same pixels, bit for bit.

Frames and axes (formats/geometry.md): volumes are in the LPS patient frame (+x toward the
patient's Left, +y Posterior, +z Superior), centred on the origin. numpy arrays of volumes
are indexed ``array[k, j, i]`` (z, y, x): the last axis varies fastest, as fvr's x.
Images are float32 arrays (H, W), row 0 at the top, columns along the image's right.

Errors: ``ValueError`` for bad arguments, ``OSError`` (``FileNotFoundError``,
``PermissionError``) for files that cannot be read or written, ``StoreError`` for a damaged
spectrum store; each with the library's message.
"""

from os import PathLike
from typing import Mapping, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str
DEFAULT_BATCH_MEMORY: int

_Path = Union[str, PathLike]
_Vec3 = Sequence[float]
_Size = Union[int, Tuple[int, int], str]
_Bytes = Union[int, str]
_ViewLike = Union["View", str, _Vec3, Tuple[_Vec3, _Vec3]]
_Attr = Union[str, int, float, Sequence[float], Sequence[int]]

class StoreError(Exception):
    """A spectrum store that fails its checks (bad magic, truncated, a corrupt brick)."""

class Input:
    """What ``open`` found: a volume in memory (an ``fvr.Volume``), a ``.fvol`` volume store
    (streamed, samples not loaded) or a ``.fvrs`` spectrum store."""

    @property
    def kind(self) -> str:
        """"volume", "fvol" or "store"."""
    @property
    def dims(self) -> Tuple[int, int, int]:
        """(nx, ny, nz) in LPS; the numpy shape of ``array()`` is (nz, ny, nx)."""
    @property
    def spacing(self) -> Tuple[float, float, float]:
        """(sx, sy, sz) in world units (mm)."""
    @property
    def path(self) -> Union[str, None]: ...
    @property
    def warnings(self) -> list[str]: ...
    @property
    def notes(self) -> list[str]:
        """What was done to the values on reading (CT in HU converted, ...)."""
    def array(self) -> Union[npt.NDArray[np.float32], None]:
        """The samples, float32 (nz, ny, nx) in LPS (a copy); None unless in memory."""
    @property
    def shares_array(self) -> bool:
        """Whether the volume reads a numpy array's buffer without a copy (see Volume)."""

class Volume(Input):
    """A volume in memory, in LPS.

    ``array`` is indexed [k, j, i] (numpy's (z, y, x), as SimpleITK's
    ``GetArrayFromImage``); ``spacing`` is (sx, sy, sz) for i, j, k; ``direction`` (nine
    numbers row-major or 3×3, SimpleITK's ``GetDirection()``) has as column c the LPS
    direction of index axis c (None: identity); ``origin`` is checked and recorded but places
    nothing (fvr centres volumes on the origin). Flipped or permuted axes are reordered into
    LPS and oblique ones resampled, as the file readers do. Values are used as given (no
    Hounsfield conversion). A C-contiguous, aligned float32 array with the identity (or no)
    direction is not copied: the volume reads the array's buffer and keeps a reference to it,
    so do not write to the array while fvr uses the volume (``shares_array`` says whether it
    does). Other dtypes, strides or directions are converted in one copy. NaN or ±Inf samples
    raise ValueError.
    """

    def __init__(
        self,
        array: npt.ArrayLike,
        spacing: _Vec3,
        direction: Union[npt.ArrayLike, None] = None,
        origin: Union[_Vec3, None] = None,
    ) -> None: ...

class View:
    """A view: ``View(dir, up=None)`` (the direction the rays travel, the up hint, default
    +y) or ``View(name)`` ("ap", "pa", "lat-left", "lat-right", "axial",
    "axial-superior")."""

    def __init__(self, dir: Union[str, _Vec3], up: Union[_Vec3, None] = None) -> None: ...
    @property
    def forward(self) -> Tuple[float, float, float]: ...
    @property
    def right(self) -> Tuple[float, float, float]: ...
    @property
    def up(self) -> Tuple[float, float, float]: ...

class Frame:
    """A rendered view with its header."""

    @property
    def image(self) -> npt.NDArray[np.float32]:
        """float32 (H, W), row 0 at the top."""
    @property
    def attributes(self) -> dict[str, object]:
        """The EXR header attributes ``write`` writes (formats/exr.md): the view's (fvrMode,
        fvrDir, ...) and its provenance (fvrInput, fvrStore, fvrCombinedBands, ...)."""
    def write(
        self,
        path: _Path,
        png: Union[_Path, None] = None,
        compression: str = "zip",
        alpha: bool = False,
        data_window: str = "full",
    ) -> None:
        """Writes the EXR ``fvr render`` writes for this view (and a PNG preview)."""

class Spectra:
    """Spectra ready to render from (``prepare``, ``open_store``)."""

    @property
    def dims(self) -> Tuple[int, int, int]: ...
    @property
    def spacing(self) -> Tuple[float, float, float]: ...
    @property
    def bands(self) -> list[str]: ...
    @property
    def kernel(self) -> str: ...
    @property
    def pad(self) -> float: ...
    @property
    def store(self) -> Union[str, None]:
        """The store file read (None: transformed in memory)."""
    @property
    def origin(self) -> str:
        """"built", "opened", "reused" or "prepared"."""
    @property
    def in_memory(self) -> bool: ...
    def render(
        self,
        dir: Union[_ViewLike, None] = None,
        up: Union[_Vec3, None] = None,
        size: Union[_Size, None] = None,
        pixel: Union[float, None] = None,
        mode: str = "xray",
        *,
        k: Union[int, None] = None,
        lmax: Union[int, None] = None,
        tolerance: Union[float, None] = None,
        light: Union[_Vec3, None] = None,
        depth_cue: Union[Tuple[float, float], None] = None,
        gradient: Union[str, None] = None,
        voxel_model: Union[str, None] = None,
        sh_window: Union[str, None] = None,
    ) -> npt.NDArray[np.float32]:
        """One view: float32 (H, W), row 0 at the top. Defaults as the CLI's (``dir``
        (0, 0, -1); ``size`` holds the whole volume in every view; ``pixel`` the smallest
        spacing); mode keywords default to what was given to ``prepare``. A mode keyword
        given here that ``mode`` does not read (``k`` outside contours, ``light`` outside
        shading, ``depth_cue`` outside X-ray; ``lmax``, ``tolerance``, ``gradient``,
        ``sh_window`` with X-ray) raises ``ValueError``."""
    def render_frame(
        self,
        dir: Union[_ViewLike, None] = None,
        up: Union[_Vec3, None] = None,
        size: Union[_Size, None] = None,
        pixel: Union[float, None] = None,
        mode: str = "xray",
        *,
        k: Union[int, None] = None,
        lmax: Union[int, None] = None,
        tolerance: Union[float, None] = None,
        light: Union[_Vec3, None] = None,
        depth_cue: Union[Tuple[float, float], None] = None,
        gradient: Union[str, None] = None,
        voxel_model: Union[str, None] = None,
        sh_window: Union[str, None] = None,
    ) -> Frame:
        """``render``, returning the image with its header (``Frame.write``)."""
    def render_views(
        self,
        views: Sequence[_ViewLike],
        size: Union[_Size, None] = None,
        pixel: Union[float, None] = None,
        mode: str = "xray",
        *,
        batch_memory: Union[_Bytes, None] = None,
        k: Union[int, None] = None,
        lmax: Union[int, None] = None,
        tolerance: Union[float, None] = None,
        light: Union[_Vec3, None] = None,
        depth_cue: Union[Tuple[float, float], None] = None,
        gradient: Union[str, None] = None,
        voxel_model: Union[str, None] = None,
        sh_window: Union[str, None] = None,
    ) -> npt.NDArray[np.float32]:
        """Many views: float32 (N, H, W), in batches, the GIL released."""

def open(
    path: _Path,
    *,
    hu: str = "auto",
    window: Union[Tuple[float, float], None] = None,
    rescale: Union[Tuple[float, float], None] = None,
    nan_as: Union[float, None] = None,
    allow_external_data: bool = False,
) -> Input:
    """Any input fvr reads (NRRD, NIfTI-1, MetaImage, DICOM, .fvol, .fvrs), in LPS; CT in HU
    converted by default. A volume is returned as a ``Volume``."""

def prepare(
    input: Input,
    modes: Union[str, Sequence[str], None] = None,
    *,
    quality: Union[str, None] = None,
    max_error: Union[float, None] = None,
    pad: Union[float, None] = None,
    interp: Union[str, None] = None,
    memory: Union[_Bytes, None] = None,
    cache: Union[bool, _Path, None] = None,
    store: Union[_Path, None] = None,
    views: Union[int, Sequence[_ViewLike], None] = None,
    k: Union[int, None] = None,
    lmax: Union[int, None] = None,
    tolerance: Union[float, None] = None,
    light: Union[_Vec3, None] = None,
    depth_cue: Union[Tuple[float, float], None] = None,
    gradient: Union[str, None] = None,
    voxel_model: Union[str, None] = None,
    sh_window: Union[str, None] = None,
) -> Spectra:
    """The spectra the modes need, as ``fvr render`` obtains them: a cached store reused or
    prepared (``cache=True``, the default; a path: that cache folder), in memory only
    (``cache=False``), or prepared into the file ``store`` (not with ``cache=False``). ``views``: how many views will be
    rendered, if known (the store is then read as the CLI reads it for them), or the views
    themselves (e.g. ``turntable(72)``): for one contour or shaded mode whose views' weights
    span few dimensions the store then holds just those combined bands, as ``fvr render
    --turntable`` prepares it, and serves those views only. A mode keyword none of ``modes``
    reads raises ``ValueError``, as ``render``'s do."""

def open_store(
    path: _Path,
    *,
    memory: Union[_Bytes, None] = None,
    views: Union[int, Sequence[_ViewLike], None] = None,
) -> Spectra:
    """A ``.fvrs`` spectrum store to render from; a damaged one raises ``StoreError``."""

def turntable(
    n: int, axis: Union[_Vec3, None] = None, elevation: float = 0.0
) -> list[View]:
    """The CLI's ``--turntable N --axis --elevation`` views (axis default +z)."""

@overload
def write_exr(
    path: _Path,
    image_or_layers: Union[Frame, Sequence[Frame]],
    attributes: None = None,
    *,
    compression: str = "zip",
) -> None: ...
@overload
def write_exr(
    path: _Path,
    image_or_layers: Union[npt.ArrayLike, Mapping[str, npt.ArrayLike]],
    attributes: Union[Mapping[str, _Attr], None] = None,
    *,
    compression: str = "zip",
) -> None: ...

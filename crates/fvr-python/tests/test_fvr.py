"""Tests of the Python module `fvr` (crates/fvr-python), run by tools/test.sh with pytest.

The CLI (`target/release/fvr`, or $FVR_BIN) is the reference: the same settings must give the
same pixels, bit for bit. Its EXR files are read with the independent PyPI OpenEXR reader.
"""

import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]
FVR_BIN = Path(os.environ.get("FVR_BIN", ROOT / "target" / "release" / "fvr"))

import fvr  # noqa: E402


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    """Every test has a cache of its own, shared by the CLI and the module."""
    monkeypatch.setenv("FVR_CACHE", str(tmp_path / "cache"))


def cli(*args):
    if not FVR_BIN.exists():
        pytest.fail(f"{FVR_BIN} is missing: build it with `cargo build --release`")
    r = subprocess.run([str(FVR_BIN), *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, f"fvr {' '.join(map(str, args))}: {r.stderr}"
    return r


def read_exr(path):
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        channels = {k: np.array(v.pixels) for k, v in f.channels().items()}
        return channels, dict(f.header())


def gaussians(tmp_path, size="24x28x20", spacing="1,1,1.25", seed=4):
    path = tmp_path / "g.nrrd"
    cli("phantom", "gaussians", "--size", size, "--spacing", spacing, "--seed", seed, "-o", path)
    return path


# --- the same pixels as the CLI -------------------------------------------------------


def test_render_equals_the_cli_bit_for_bit(tmp_path):
    vol = gaussians(tmp_path)
    out = tmp_path / "cli.exr"
    cli("render", vol, "-o", out, "--dir", "1,-2,0.5", "--up", "0,0,1", "--size", "60x50",
        "--no-cache", "-q")
    want = read_exr(out)[0]["Y"]
    spectra = fvr.prepare(fvr.open(vol), cache=False)
    assert spectra.origin == "built" and spectra.store is None
    got = spectra.render((1, -2, 0.5), up=(0, 0, 1), size=(60, 50))
    assert got.dtype == np.float32 and got.shape == (50, 60)
    assert want.dtype == np.float32
    assert np.array_equal(got, want)
    assert np.abs(got).max() > 1.0  # not an empty image


def test_contour_from_the_cache_equals_the_cli_and_reuses_its_store(tmp_path):
    vol = gaussians(tmp_path, size="20x22x18", seed=3)
    out = tmp_path / "c.exr"
    cli("render", vol, "-o", out, "--view", "lat-left", "--mode", "contour", "--lmax", "4",
        "--gradient", "gaussian:1", "--quality", "balanced", "--pixel", "0.9", "-q")
    want = read_exr(out)[0]["Y"]
    spectra = fvr.prepare(fvr.open(vol), modes=["contour"], lmax=4, gradient="gaussian:1",
                          quality="balanced", views=1)
    assert spectra.origin == "reused", "the CLI's cached store serves the same request"
    got = spectra.render("lat-left", pixel=0.9, mode="contour")
    assert np.array_equal(got, want)
    assert got.max() > 0


def test_a_draft_render_from_the_cache_equals_the_cli(tmp_path):
    vol = gaussians(tmp_path, size="18x20x16", seed=8)
    out = tmp_path / "d.exr"
    cli("render", vol, "-o", out, "--dir", "2,1,-1", "--quality", "draft", "-q")
    want = read_exr(out)[0]["Y"]
    spectra = fvr.prepare(fvr.open(vol), quality="draft", views=1)
    assert spectra.origin == "reused"
    assert np.array_equal(spectra.render((2, 1, -1)), want)


def test_render_views_equals_a_cli_turntable(tmp_path):
    vol = gaussians(tmp_path, size="16x18x14", seed=2)
    cli("render", vol, "-o", tmp_path / "t.exr", "--turntable", "5", "--elevation", "15",
        "--no-cache", "-q")
    spectra = fvr.prepare(fvr.open(vol), cache=False)
    stack = spectra.render_views(fvr.turntable(5, elevation=15))
    assert stack.dtype == np.float32 and stack.shape[0] == 5
    for i in range(5):
        want = read_exr(tmp_path / f"t.{i:04d}.exr")[0]["Y"]
        assert np.array_equal(stack[i], want), f"frame {i}"
    assert not np.array_equal(stack[0], stack[1])


def test_prepare_given_a_turntable_shapes_the_store_as_the_cli_does(tmp_path):
    vol = gaussians(tmp_path, size="16x18x14", seed=6)
    series = ("--mode", "contour", "--k", "8", "--lmax", "8")
    r = cli("render", vol, "-o", tmp_path / "t.exr", "--turntable", "12", "--elevation", "0",
            *series)
    assert "span 6 of the mode's 45 bands" in r.stderr, r.stderr  # 12 frames alias m, 12 − m
    turn = fvr.turntable(12, elevation=0)
    spectra = fvr.prepare(fvr.open(vol), modes="contour", k=8, lmax=8, views=turn)
    assert spectra.origin == "reused", "the CLI's combined store serves the same turntable"
    assert len(spectra.bands) == 6
    stack = spectra.render_views(turn, mode="contour")
    for i in range(12):
        want = read_exr(tmp_path / f"t.{i:04d}.exr")[0]["Y"]
        assert np.array_equal(stack[i], want), f"frame {i}"
    # Its frames' headers say so (fvrCombinedBands: 6 combinations of the mode's 45 bands).
    frame = spectra.render_frame(turn[3], mode="contour")
    frame.write(tmp_path / "f3.exr")
    header = read_exr(tmp_path / "f3.exr")[1]
    assert tuple(header["fvrCombinedBands"]) == (6, 45), header
    assert frame.attributes["fvrCombinedBands"] == (6, 45)
    assert frame.attributes["fvrStore"] == str(spectra.store)
    # Such a handle serves its views only: a batch holding another is refused whole.
    with pytest.raises(ValueError, match="view 1 of 2 .*not among them"):
        spectra.render_views([turn[0], (0, 0, -1)], mode="contour")
    # Into a file, as `fvr prepare --turntable -o`; a count of views shapes nothing.
    stored = fvr.prepare(fvr.open(vol), modes="contour", k=8, lmax=8, views=turn,
                         store=tmp_path / "t.fvrs")
    assert len(stored.bands) == 6 and stored.store == tmp_path / "t.fvrs"
    general = fvr.prepare(fvr.open(vol), modes="contour", k=8, lmax=8, views=12,
                          cache=tmp_path / "other-cache")
    assert len(general.bands) == 45
    with pytest.raises(ValueError, match="views: give at least one view"):
        fvr.prepare(fvr.open(vol), views=[], cache=False)
    with pytest.raises(ValueError, match="give one of them"):
        fvr.prepare(fvr.open(vol), cache=False, store=tmp_path / "never.fvrs")
    assert not (tmp_path / "never.fvrs").exists()


def test_frame_write_is_the_cli_file(tmp_path):
    vol = gaussians(tmp_path, size="16", seed=5)
    cli("render", vol, "-o", tmp_path / "cli.exr", "--view", "ap", "--no-cache", "-q")
    frame = fvr.prepare(fvr.open(vol), cache=False).render_frame("ap")
    frame.write(tmp_path / "py.exr")
    (want, want_h), (got, got_h) = read_exr(tmp_path / "cli.exr"), read_exr(tmp_path / "py.exr")
    assert np.array_equal(got["Y"], want["Y"])
    assert np.array_equal(frame.image, want["Y"])
    for key in ["fvrMode", "fvrDir", "fvrUp", "fvrPixelSize", "fvrInterp", "fvrPad",
                "worldToCamera", "worldToNDC", "fvrVoxelModel"]:
        assert key in want_h, key
        assert str(got_h[key]) == str(want_h[key]), key
    assert frame.attributes["fvrMode"] == "xray"
    assert frame.attributes["fvrDir"] == (0.0, 1.0, 0.0)


def test_a_store_prepared_from_python_renders_as_the_cli_renders_it(tmp_path):
    vol = gaussians(tmp_path, size="18x16x14", seed=6)
    store = tmp_path / "s.fvrs"
    spectra = fvr.prepare(fvr.open(vol), modes="xray", store=store, quality="draft", views=1)
    assert spectra.store == store and spectra.origin == "opened"
    cli("render", store, "-o", tmp_path / "s.exr", "--dir", "0,1,1", "-q")
    want = read_exr(tmp_path / "s.exr")[0]["Y"]
    assert np.array_equal(spectra.render((0, 1, 1)), want)
    assert np.array_equal(fvr.open_store(store, views=1).render((0, 1, 1)), want)


# --- closed forms and numpy volumes ---------------------------------------------------


def test_a_gaussian_blob_projects_to_its_closed_form():
    # rho(p) = exp(-|p - m|^2 / (2 s^2)) integrates along a ray to sqrt(2 pi) s exp(-d^2/(2 s^2)),
    # d the distance of the ray from m. Voxel centres per formats/geometry.md.
    nx, ny, nz = 40, 44, 36
    spacing = (1.0, 1.0, 1.25)
    m, s = np.array([2.0, -3.0, 1.5]), 3.2
    z, y, x = np.meshgrid(*[(np.arange(n) - (n - 1) / 2) * h
                            for n, h in zip((nz, ny, nx), spacing[::-1])], indexing="ij")
    rho = np.exp(-((x - m[0]) ** 2 + (y - m[1]) ** 2 + (z - m[2]) ** 2) / (2 * s * s))
    vol = fvr.Volume(rho.astype(np.float32), spacing)
    assert vol.dims == (nx, ny, nz)
    spectra = fvr.prepare(vol, cache=False, voxel_model="band-limited")
    view = fvr.View((1, -2, 0.5), up=(0, 0, 1))
    W, H, pixel = 80, 70, 1.1
    img = spectra.render(view, size=(W, H), pixel=pixel)
    f, r, u = (np.array(v) for v in (view.forward, view.right, view.up))
    c, row = np.meshgrid(np.arange(W), np.arange(H))
    p = (((c - (W - 1) / 2) * pixel)[..., None] * r
         + (((H - 1) / 2 - row) * pixel)[..., None] * u)
    q = p - m
    q -= (q @ f)[..., None] * f
    want = np.sqrt(2 * np.pi) * s * np.exp(-(q ** 2).sum(-1) / (2 * s * s))
    err = np.linalg.norm(img - want) / np.linalg.norm(want)
    assert err < 1e-4, err
    # Row 0 is the top: the blob sits below the centre when m is below (m · u < 0)?
    top_heavy = img[: H // 2].sum() > img[H // 2:].sum()
    assert top_heavy == (m @ u > 0)


def write_nrrd(path, array_zyx, spacing, direction, origin):
    """A float NRRD in LPS with `space directions` (column c of `direction` for axis c)."""
    d = np.asarray(direction, dtype=float).reshape(3, 3)
    dirs = " ".join("(" + ",".join(repr(float(v)) for v in d[:, c] * spacing[c]) + ")"
                    for c in range(3))
    nz, ny, nx = array_zyx.shape
    header = (f"NRRD0004\ntype: float\ndimension: 3\nspace: left-posterior-superior\n"
              f"sizes: {nx} {ny} {nz}\nspace directions: {dirs}\n"
              f"kinds: domain domain domain\nendian: little\nencoding: raw\n"
              f"space origin: ({','.join(repr(float(v)) for v in origin)})\n\n")
    path.write_bytes(header.encode() + np.ascontiguousarray(array_zyx, "<f4").tobytes())


@pytest.mark.parametrize("name,direction", [
    ("identity", None),
    # i toward anterior, j superior, k left: permuted and flipped, reordered exactly.
    ("permuted", [[0, 0, 1], [-1, 0, 0], [0, 1, 0]]),
    # 20 degrees about z: oblique, resampled onto an LPS grid.
    ("oblique", [[np.cos(0.35), -np.sin(0.35), 0], [np.sin(0.35), np.cos(0.35), 0], [0, 0, 1]]),
])
def test_a_numpy_volume_equals_the_same_volume_as_nrrd(tmp_path, name, direction):
    rng = np.random.default_rng(7)
    array = rng.random((10, 12, 14)).astype(np.float32)  # (z, y, x)
    spacing, origin = (1.0, 1.5, 2.0), (-5.0, 3.0, 10.0)
    path = tmp_path / f"{name}.nrrd"
    write_nrrd(path, array, spacing,
               direction if direction is not None else np.eye(3), origin)
    from_file = fvr.open(path, hu="off")
    from_numpy = fvr.Volume(array, spacing, direction=direction, origin=origin)
    assert from_numpy.dims == from_file.dims and from_numpy.spacing == from_file.spacing
    assert np.array_equal(from_numpy.array(), from_file.array())
    if name == "identity":
        assert np.array_equal(from_numpy.array(), array)
    if name == "permuted":
        # L from k (10), P from i reversed (14), S from j (12).
        assert from_numpy.dims == (10, 14, 12)
    a = fvr.prepare(from_numpy, cache=False).render((1, 2, 3))
    b = fvr.prepare(from_file, cache=False).render((1, 2, 3))
    assert np.array_equal(a, b) and a.max() > 0


def test_arrays_of_other_layouts_and_types_give_the_same_volume():
    rng = np.random.default_rng(1)
    a = rng.random((6, 7, 8)).astype(np.float32)
    base = fvr.Volume(a, (1, 1, 1)).array()
    assert np.array_equal(base, a)
    fortran = np.asfortranarray(a)
    assert np.array_equal(fvr.Volume(fortran, (1, 1, 1)).array(), a)
    assert np.array_equal(fvr.Volume(a.astype(np.float64), (1, 1, 1)).array(), a)
    strided = np.zeros((6, 7, 16), np.float32)
    strided[:, :, ::2] = a
    assert np.array_equal(fvr.Volume(strided[:, :, ::2], (1, 1, 1)).array(), a)
    assert np.array_equal(fvr.Volume(a.tolist(), (1, 1, 1)).array(), a)


def test_a_c_contiguous_float32_array_is_shared_not_copied():
    rng = np.random.default_rng(2)
    a = rng.random((20, 18, 16)).astype(np.float32)
    shared = fvr.Volume(a, (1.0, 0.9, 1.2))
    assert shared.shares_array
    # The other layouts, types and directions are converted in one copy.
    copied = fvr.Volume(np.asfortranarray(a), (1.0, 0.9, 1.2))
    assert not copied.shares_array
    # Another dtype is converted once, by numpy, into an array the volume then shares.
    assert fvr.Volume(a.astype(np.float64), (1, 1, 1)).shares_array
    assert not fvr.Volume(a, (1, 1, 1), direction=(-1, 0, 0, 0, 1, 0, 0, 0, 1)).shares_array
    # The same projection either way, and the array's reference keeps the buffer alive.
    want = fvr.prepare(copied, cache=False).render((0.3, -1.0, 0.4))
    spectra = fvr.prepare(shared, cache=False)
    del shared
    got = spectra.render((0.3, -1.0, 0.4))
    assert np.array_equal(got, want)
    vol = fvr.Volume(a, (1.0, 0.9, 1.2))
    del a
    assert np.array_equal(fvr.prepare(vol, cache=False).render((0.3, -1.0, 0.4)), want)


# --- errors ---------------------------------------------------------------------------


def test_bad_input_raises_the_python_exceptions_with_the_library_messages(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        fvr.open(tmp_path / "missing.nrrd")
    bad = tmp_path / "bad.nrrd"
    bad.write_text("NRRD0004\ntype: float\ndimension: 3\nsizes: 4 4\n\n")
    with pytest.raises(ValueError, match="bad.nrrd"):
        fvr.open(bad)
    a = np.ones((4, 5, 6), np.float32)
    with pytest.raises(ValueError, match="spacing"):
        fvr.Volume(a, (1, -1, 1))
    with pytest.raises(ValueError, match="3-D"):
        fvr.Volume(np.ones((4, 5), np.float32), (1, 1, 1))
    nan = a.copy()
    nan[1, 2, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fvr.Volume(nan, (1, 1, 1))
    with pytest.raises(ValueError, match="direction"):
        fvr.Volume(a, (1, 1, 1), direction=[1, 0, 0])
    vol = fvr.Volume(a, (1, 1, 1))
    with pytest.raises(ValueError, match="quality"):
        fvr.prepare(vol, quality="perfect", cache=False)
    with pytest.raises(ValueError, match="not both"):
        fvr.prepare(vol, quality="draft", max_error=1e-3, cache=False)
    with pytest.raises(ValueError, match="mode"):
        fvr.prepare(vol, modes="xrays", cache=False)
    with pytest.raises(TypeError):
        fvr.prepare(str(bad))
    spectra = fvr.prepare(vol, cache=False)
    with pytest.raises(ValueError, match="non-zero"):
        spectra.render((0, 0, 0))
    with pytest.raises(ValueError, match="contour mode needs"):
        spectra.render((0, 0, 1), mode="contour")
    with pytest.raises(ValueError, match="named view|expected"):
        spectra.render("sideways")
    with pytest.raises(OSError):
        fvr.write_exr(tmp_path / "no" / "dir" / "x.exr", np.zeros((4, 4), np.float32))
    # A keyword no mode of the call reads is refused, not ignored (as the CLI's flags).
    with pytest.raises(ValueError, match="k applies to mode=contour only"):
        fvr.prepare(vol, modes=["xray"], k=4, cache=False)
    with pytest.raises(ValueError, match="light applies to mode=shaded only"):
        spectra.render((0, 0, 1), light=(1, 0, 0))
    with pytest.raises(ValueError, match="depth_cue applies to mode=xray only"):
        fvr.prepare(vol, modes=["contour"], depth_cue=(1, 0.5), lmax=2, cache=False)
    # The modes themselves are checked as the CLI's --mode is (the library's requests).
    with pytest.raises(ValueError, match="modes: contour is given twice"):
        fvr.prepare(vol, modes=["contour", "xray", "contour"], lmax=2, cache=False)
    with pytest.raises(ValueError, match="modes: give at least one of"):
        fvr.prepare(vol, modes=[], cache=False)


def test_a_corrupt_store_raises_store_error(tmp_path):
    vol = gaussians(tmp_path, size="16", seed=1)
    store = tmp_path / "s.fvrs"
    fvr.prepare(fvr.open(vol), store=store)
    data = bytearray(store.read_bytes())
    mid = len(data) * 3 // 4
    data[mid:mid + 64] = bytes(b ^ 0x5A for b in data[mid:mid + 64])
    store.write_bytes(bytes(data))
    with pytest.raises(fvr.StoreError, match="s.fvrs"):
        fvr.open_store(store).render((0, 0, 1))
    not_a_store = tmp_path / "x.fvrs"
    not_a_store.write_bytes(b"\0" * 64)
    with pytest.raises(fvr.StoreError, match="not an fvr spectrum store"):
        fvr.open_store(not_a_store)


# --- the GIL ------------------------------------------------------------------------


def test_the_gil_is_released_while_views_render():
    rng = np.random.default_rng(3)
    spectra = fvr.prepare(fvr.Volume(rng.random((48, 48, 48), np.float32), (1, 1, 1)),
                          cache=False)
    count, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        time.sleep(0.05)
        # One call long enough to tell, whatever this machine's speed: more views until the
        # call lasts 50 ms (the measure is of one call: between calls Python releases the
        # GIL anyway).
        n = 48
        for _ in range(6):
            views = fvr.turntable(n)
            before = count[0]
            start = time.perf_counter()
            stack = spectra.render_views(views)
            seconds = time.perf_counter() - start
            during = count[0] - before
            if seconds > 0.05:
                break
            n *= 4
    finally:
        stop.set()
        t.join()
    assert stack.shape[0] == n
    assert seconds > 0.05, (n, seconds)
    # With the GIL held for the whole call the other thread could not count at all.
    assert during > 10_000, (during, seconds)


# --- EXR output ---------------------------------------------------------------------


def test_write_exr_layers_and_attributes(tmp_path):
    rng = np.random.default_rng(2)
    a, b = rng.random((5, 7), np.float32), rng.random((5, 7), np.float32)
    path = tmp_path / "l.exr"
    fvr.write_exr(path, {"xray": a, "contour": b},
                  {"note": "hi", "count": 3, "scale": 0.5, "dir": (1.0, 0.0, 0.5)})
    ch, header = read_exr(path)
    assert np.array_equal(ch["xray.Y"], a) and np.array_equal(ch["contour.Y"], b)
    assert header["note"] == "hi" and header["count"] == 3 and header["scale"] == 0.5
    assert tuple(header["dir"]) == (1.0, 0.0, 0.5)
    fvr.write_exr(tmp_path / "y.exr", a)
    assert np.array_equal(read_exr(tmp_path / "y.exr")[0]["Y"], a)
    with pytest.raises(ValueError, match="attributes"):
        fvr.write_exr(path, a, {"bad": object()})

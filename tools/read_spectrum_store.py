#!/usr/bin/env python3
"""An independent reader of spectrum stores, written from formats/spectrum.md alone (it shares
no code with crates/fvr-store): parses header, footer, index and the bincode manifest, checks
every checksum, decodes bricks (codec None; zstd when the `zstandard` module is installed),
and optionally prints rows or checks the samples against numpy's FFT of the volume,
deapodized for the recorded kernel with the kernel definitions of formats/spectrum.md
("Kernels"). Pure python + numpy.

Usage:
  tools/read_spectrum_store.py STORE.fvrs            # print the manifest, verify everything
  tools/read_spectrum_store.py --check-compat crates/fvr-store/tests/data/v1-f32.fvrs
  tools/read_spectrum_store.py STORE.fvrs [--rows KY,KZ [KY,KZ ...]]
                               [--check-fft VOLUME.f32 [--tolerance T]] [--deapodization]

  --rows KY,KZ ...   after verifying, print every stored value of those rows (all columns,
                     halo included, all bands), one per line:
                         value KY KZ C BAND RE IM
                     C the stored column (kx = C - halo), BAND the index in the manifest's
                     band list, RE and IM the sample exactly as decoded (binary64, Python
                     repr: shortest text that reads back to the same double; the f32 value
                     widened, or the f16 value times its f32 scale).
  --check-fft RAW    RAW holds the input volume as little-endian f32, x fastest, the
                     manifest's dims: compare every `Density` and `Moment` band with numpy's
                     FFT (binary64) of the deapodized, centred, zero-padded band; fails when
                     max |difference| / max |F| of a band exceeds the tolerance (default
                     1e-5 for f32 stores, 1e-3 for f16). SH bands are not checked.
  --deapodization    print the per-axis deapodization factors (1/psi_hat or 1/D, by the
                     manifest's rule), one per line:
                         deapod AXIS I VALUE
  --check-compat     the committed compatibility stores: --check-fft with the closed-form
                     volume of crates/fvr-store/tests/compat.rs.

Exit status 0 when everything checks out; a failed check raises (status 1).
"""
import argparse
import math
import struct
import zlib

import numpy as np

MAGIC = b"FVRSPEC\0"


class Reader:
    def __init__(self, b, pos=0):
        self.b, self.pos = b, pos

    def byte(self):
        v = self.b[self.pos]
        self.pos += 1
        return v

    def raw(self, n):
        v = self.b[self.pos:self.pos + n]
        self.pos += n
        return v

    def varint(self):
        v = self.byte()
        if v < 251:
            return v
        size = {251: 2, 252: 4, 253: 8}[v]
        return int.from_bytes(self.raw(size), "little")

    def zigzag(self):
        v = self.varint()
        return (v >> 1) ^ -(v & 1)

    def f64(self):
        return struct.unpack("<d", self.raw(8))[0]

    def string(self):
        return self.raw(self.varint()).decode("utf-8")


def read_bands(r):
    bands = []
    for _ in range(r.varint()):
        v = r.varint()
        if v == 0:
            bands.append(("density",))
        elif v == 1:
            bands.append(("sh", r.varint(), r.zigzag()))
        elif v == 2:
            bands.append(("moment", r.byte()))
        elif v == 3:
            bands.append(("combined", r.varint()))
        else:
            raise ValueError(f"unknown band variant {v}")
    return bands


def parse_manifest(b):
    r = Reader(b)
    m = {}
    m["format_version"] = r.varint()
    m["fvr_version"] = r.string()
    m["content_hash"] = r.raw(32).hex()
    m["dims"] = [r.varint() for _ in range(3)]
    m["spacing"] = [r.f64() for _ in range(3)]
    m["pad"] = r.f64()
    m["padded"] = [r.varint() for _ in range(3)]
    m["kernel"] = {"family": r.string(), "width": r.varint(), "beta": r.f64()}
    m["bands"] = read_bands(r)
    m["gradient"] = r.string() if r.byte() == 1 else None
    m["precision"] = ["f32", "f16"][r.varint()]
    m["shuffle"] = bool(r.byte())
    codec = r.varint()
    m["codec"] = "none" if codec == 0 else f"zstd:{r.zigzag()}"
    m["brick"] = [r.varint(), r.varint()]
    m["row_len"] = r.varint()
    m["halo"] = r.varint()
    m["transform"] = r.string()
    # Version 2 appended the deapodization rule and the band combination; version 1 stores
    # divided by psi_hat and combine nothing.
    m["deapodization"] = r.string() if m["format_version"] >= 2 else "continuous"
    assert m["deapodization"] in ("continuous", "discrete"), m["deapodization"]
    m["combination"] = None
    if m["format_version"] >= 2 and r.byte() == 1:
        sources = read_bands(r)
        rows = [[r.f64() for _ in range(r.varint())] for _ in range(r.varint())]
        assert all(len(row) == len(sources) for row in rows), "combination rows"
        assert m["bands"] == [("combined", i) for i in range(len(rows))], "combined bands"
        m["combination"] = {"sources": sources, "rows": rows}
    # Version 3 appended the value exponent e (the bands are transforms of rho * 2^-e);
    # earlier versions imply 0, and version 3 is written only for e > 0.
    m["value_exponent"] = r.varint() if m["format_version"] >= 3 else 0
    if m["format_version"] == 3:
        assert m["value_exponent"] > 0, "a version-3 manifest holds e > 0"
    elif m["format_version"] < 3:
        assert m["value_exponent"] == 0, "value exponent vs version"
    # Version 4 appended the source (a string) and the creation time (u64 seconds since
    # 1970); earlier versions imply "" and 0.
    m["source"] = r.string() if m["format_version"] >= 4 else ""
    m["created_unix"] = r.varint() if m["format_version"] >= 4 else 0
    # Version 5 appended the band groups (a sequence of band counts, at least two summing to
    # the band count); earlier versions imply one group of every band.
    if m["format_version"] >= 5:
        m["groups"] = [r.varint() for _ in range(r.varint())]
        assert len(m["groups"]) >= 2 and min(m["groups"]) >= 1, f"groups {m['groups']}"
        assert sum(m["groups"]) == len(m["bands"]), "groups do not sum to the band count"
    else:
        m["groups"] = [len(m["bands"])]
    assert r.pos == len(b), f"manifest has {len(b) - r.pos} trailing bytes"
    return m


def crc(b):
    return zlib.crc32(b) & 0xFFFFFFFF


def open_store(path):
    b = open(path, "rb").read()
    assert b[:8] == MAGIC, "bad header magic"
    version, flags = struct.unpack_from("<II", b, 8)
    assert version in (1, 2, 3, 4, 5), f"version {version}"
    f = b[-64:]
    assert f[56:64] == MAGIC, "footer magic missing (truncated?)"
    index_off, count, man_off, man_len, index_crc, man_crc, fversion = struct.unpack_from(
        "<QQQQIII", f, 0
    )
    assert fversion == version
    assert crc(f[:48]) == struct.unpack_from("<I", f, 48)[0], "footer CRC"
    index = b[index_off:index_off + 24 * count]
    assert crc(index) == index_crc, "index CRC"
    manifest = b[man_off:man_off + man_len]
    assert crc(manifest) == man_crc, "manifest CRC"
    m = parse_manifest(manifest)
    assert m["format_version"] == version, "manifest version differs from the footer's"
    entries = [struct.unpack_from("<QIII", index, 24 * i) for i in range(count)]
    for i, (off, stored_len, _, _) in enumerate(entries):
        assert 16 <= off and off + stored_len <= index_off, f"brick {i} outside [16, I)"
    n0, n1, n2 = m["padded"]
    by, bz = m["brick"]
    assert by > 0 and bz > 0, "zero brick extent"
    tiles = -(-n1 // by) * -(-n2 // bz)
    assert count == tiles * len(m["groups"]), f"{count} index entries"
    assert m["halo"] == halo_of(m["kernel"]), "halo disagrees with the kernel"
    assert m["row_len"] == n0 // 2 + 1 + 2 * m["halo"], "row_len disagrees with the kernel"
    return b, m, entries


def unshuffle(raw, size):
    n = len(raw) // size
    return np.frombuffer(raw, np.uint8).reshape(size, n).T.copy().tobytes()


def decode_brick(b, m, entry, n_values, nb):
    """The n_values complex samples of a brick of nb interleaved bands (its group's)."""
    off, stored_len, raw_len, c = entry
    stored = b[off:off + stored_len]
    assert crc(stored) == c, "brick CRC"
    if m["codec"] == "none":
        raw = stored
    else:
        import zstandard  # optional

        raw = zstandard.ZstdDecompressor().decompress(stored, max_output_size=raw_len)
    assert len(raw) == raw_len
    if m["precision"] == "f32":
        vals = unshuffle(raw, 4) if m["shuffle"] else raw
        v = np.frombuffer(vals, "<f4").astype(np.float64)
    else:
        scales = np.frombuffer(raw[: 4 * nb], "<f4").astype(np.float64)
        vals = unshuffle(raw[4 * nb:], 2) if m["shuffle"] else raw[4 * nb:]
        v = np.frombuffer(vals, "<f2").astype(np.float64)
        v = v.reshape(-1, nb, 2) * scales[None, :, None]
    v = v.reshape(-1, 2)
    z = v[:, 0] + 1j * v[:, 1]
    assert len(z) == n_values
    return z


def rows(b, m, entries):
    """The whole half spectrum as an array [kz][ky][c][band]."""
    n0, n1, n2 = m["padded"]
    by, bz = m["brick"]
    nb = len(m["bands"])
    row_len = m["row_len"]
    nbz = -(-n2 // bz)
    groups = m["groups"]
    first = [sum(groups[:g]) for g in range(len(groups))]
    out = np.zeros((n2, n1, row_len, nb), np.complex128)
    for i, e in enumerate(entries):
        # Brick i is tile t of band group g (i = t * G + g).
        t, g = divmod(i, len(groups))
        yb, zb = divmod(t, nbz)
        y0, z0 = yb * by, zb * bz
        ys, zs = range(y0, min(y0 + by, n1)), range(z0, min(z0 + bz, n2))
        ng = groups[g]
        z = decode_brick(b, m, e, len(ys) * len(zs) * row_len * ng, ng)
        z = z.reshape(len(zs), len(ys), row_len, ng)
        out[z0:z0 + len(zs), y0:y0 + len(ys), :, first[g]:first[g] + ng] = z
    return out


# Kernels (formats/spectrum.md, "Kernels"). Every function takes the manifest's kernel
# record {"family", "width", "beta"}; all arithmetic is binary64.

FIXED_WIDTH = {"nearest": 1, "linear": 2, "cubic": 4}


def kernel_width(k):
    w = FIXED_WIDTH.get(k["family"], k["width"])
    assert k["family"] in FIXED_WIDTH or k["family"] in ("kaiser-bessel", "es"), k
    assert w == k["width"], f"kernel {k} has the wrong width"
    return w


def halo_of(k):
    return -(-kernel_width(k) // 2)  # ceil(W / 2)


def sinc(x):
    if x == 0.0:
        return 1.0
    a = math.pi * x
    return math.sin(a) / a


def bessel_i0(x):
    q = x * x / 4.0
    term = total = k = 1.0
    while term > 1e-17 * total:
        term *= q / (k * k)
        total += term
        k += 1.0
    return total


def psi(k, z):
    """The kernel psi(z), z in grid units of the padded spectrum."""
    a = abs(z)
    fam, w, beta = k["family"], float(kernel_width(k)), k["beta"]
    if fam == "nearest":
        return 1.0 if a < 0.5 else (0.5 if a == 0.5 else 0.0)
    if fam == "linear":
        return max(1.0 - a, 0.0)
    if fam == "cubic":
        if a < 1.0:
            return (4.0 - 6.0 * a * a + 3.0 * a * a * a) / 6.0
        b = 2.0 - a
        return b * (b * b) / 6.0 if a < 2.0 else 0.0
    t = 2.0 * a / w
    s = 1.0 - t * t
    if fam == "kaiser-bessel":
        return 0.0 if s < 0.0 else bessel_i0(beta * math.sqrt(s))
    return 0.0 if s <= 0.0 else math.exp(beta * (math.sqrt(s) - 1.0))  # es


def psi_hat(k, xi):
    """The kernel's Fourier transform, integral of psi(z) exp(-2 pi i xi z) dz."""
    fam, w, beta = k["family"], float(kernel_width(k)), k["beta"]
    if fam == "nearest":
        return sinc(xi)
    if fam == "linear":
        s = sinc(xi)
        return s * s
    if fam == "cubic":
        s = sinc(xi)
        return (s * s) * (s * s)
    if fam == "kaiser-bessel":
        y = math.pi * w * xi
        d = beta * beta - y * y
        if d > 0.0:
            r = math.sqrt(d)
            return w * math.sinh(r) / r
        if d < 0.0:
            r = math.sqrt(-d)
            return w * math.sin(r) / r
        return w
    # es: composite Simpson, 2048 panels, of
    # W * int_0^{pi/2} exp(beta (cos t - 1)) cos(pi xi W sin t) cos t dt, summed in this order.
    def f(t):
        return math.exp(beta * (math.cos(t) - 1.0)) * math.cos(math.pi * xi * w * math.sin(t)) * math.cos(t)

    n = 2048
    h = (math.pi / 2.0) / n
    s = f(0.0) + f(math.pi / 2.0)
    for i in range(1, n):
        s += (4.0 if i % 2 == 1 else 2.0) * f(i * h)
    return w * s * h / 3.0


def tap_transform(k, xi):
    """D(xi): psi(0) + sum over t = 1 .. floor(W/2) of 2 psi(t) cos(2 pi t xi), in that order."""
    d = psi(k, 0.0)
    for t in range(1, kernel_width(k) // 2 + 1):
        d += 2.0 * psi(k, float(t)) * math.cos(2.0 * math.pi * float(t) * xi)
    return d


def deapodization(m, d):
    """1/psi_hat(xi) ("continuous") or 1/D(xi) ("discrete"), xi = (i - floor(N/2)) / n, for
    the N voxels of axis d."""
    k, n_vox, n_pad = m["kernel"], m["dims"][d], m["padded"][d]
    g = psi_hat if m["deapodization"] == "continuous" else tap_transform
    c = float(n_vox // 2)
    return np.array([1.0 / g(k, (i - c) / n_pad) for i in range(n_vox)])


def sh_degree_le_1(m, l, mm, vol):
    """|∇ρ|²·Y_lm(∇ρ/|∇ρ|) for l ≤ 1 from formats/spectrum.md's definitions: the real SH
    without the Condon–Shortley phase (Y00 = 1/(2√π); Y1,−1, Y10, Y11 = √(3/4π)·(y, z, x)),
    central differences with one-sided ones at the faces (numpy's gradient, edge_order 1).
    None for higher degrees or another gradient operator."""
    if l > 1 or m["gradient"] != "central":
        return None
    g = [np.gradient(vol, m["spacing"][d], axis=d, edge_order=1) if vol.shape[d] > 1
         else np.zeros_like(vol) for d in range(3)]
    g2 = g[0] ** 2 + g[1] ** 2 + g[2] ** 2
    if l == 0:
        return g2 / (2.0 * np.sqrt(np.pi))
    c = np.sqrt(3.0 / (4.0 * np.pi)) * np.sqrt(g2)
    return c * {-1: g[1], 0: g[2], 1: g[0]}[mm]


def band_volume(m, band, vol):
    """The real volume of a band, as f32: Density, Moment, SH of degree ≤ 1 and Combined bands
    of those (None otherwise)."""
    if band[0] == "density":
        return vol
    if band[0] == "sh":
        v = sh_degree_le_1(m, band[1], band[2], vol)
        return None if v is None else v.astype(np.float32).astype(np.float64)
    if band[0] == "combined":
        c = m["combination"]
        parts = [sh_degree_le_1(m, s[1], s[2], vol) if s[0] == "sh" else band_volume(m, s, vol)
                 for s in c["sources"]]
        if any(p is None for p in parts):
            return None
        return sum(w * p for w, p in zip(c["rows"][band[1]], parts)).astype(np.float32).astype(np.float64)
    if band[0] == "moment":
        d = band[1] % 3
        n, sp = m["dims"][d], m["spacing"][d]
        x = (np.arange(n) - (n - 1) / 2.0) * sp  # world coordinate of the voxel centre
        shape = [1, 1, 1]
        shape[d] = n
        return (x.reshape(shape) * vol).astype(np.float32).astype(np.float64)
    return None


def check_fft(path, b, m, entries, vol, tolerance=None):
    """Compares the bands band_volume knows (Density, Moment, SH of degree ≤ 1, Combined bands
    of those) with numpy's FFT of vol ([x][y][z], f32 values)."""
    if tolerance is None:
        tolerance = 1e-5 if m["precision"] == "f32" else 1e-3
    n = m["padded"]
    k = m["kernel"]
    deap = [deapodization(m, d) for d in range(3)]
    idx = [(np.arange(nd) - nd // 2) % n[d] for d, nd in enumerate(m["dims"])]
    spec = rows(b, m, entries)
    h = m["halo"]
    checked = 0
    for bi, band in enumerate(m["bands"]):
        rho = band_volume(m, band, vol * 2.0 ** -m["value_exponent"])
        if rho is None:
            continue
        # voxel * D0[i] * (D1[j] * D2[k]) in binary64, rounded to f32 once.
        wyz = deap[1][None, :, None] * deap[2][None, None, :]
        v = ((rho * deap[0][:, None, None]) * wyz).astype(np.float32).astype(np.float64)
        grid = np.zeros(n)
        grid[np.ix_(*idx)] = v
        F = np.fft.fftn(grid)  # [kx][ky][kz], unnormalised, exp(-2 pi i k x / n)
        worst = 0.0
        for c in range(m["row_len"]):
            kx = (c - h) % n[0]
            worst = max(worst, np.abs(spec[:, :, c, bi] - F[kx].T).max())
        scale = np.abs(F).max()
        rel = worst / scale if scale > 0 else worst
        print(f"{path}: band {band} ({k['family']}:{k['width']}) vs numpy FFT, "
              f"max |difference| / max |F| = {rel:.2e}")
        assert rel <= tolerance, f"band {band}: {rel:.3e} > tolerance {tolerance:g}"
        checked += 1
    assert checked > 0, "no band this reader can rebuild to check"


def compat_volume(m):
    nx, ny, nz = m["dims"]
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    return (np.sin(0.7 * i + 0.3 * j) * np.cos(0.5 * k) + 0.1 * ((i * j + k) % 5)).astype(
        np.float32
    ).astype(np.float64)


def raw_volume(path, m):
    nx, ny, nz = m["dims"]
    v = np.fromfile(path, "<f4")
    assert v.size == nx * ny * nz, f"{path}: {v.size} values, expected {nx}x{ny}x{nz}"
    return v.reshape(nz, ny, nx).transpose(2, 1, 0).astype(np.float64)  # -> [x][y][z]


def check_compat(path, pow2=0):
    b, m, entries = open_store(path)
    check_fft(path, b, m, entries, compat_volume(m) * 2.0 ** pow2)


def parse_row(s):
    ky, kz = s.split(",")
    return int(ky), int(kz)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("store")
    p.add_argument("--check-compat", action="store_true")
    p.add_argument("--volume-pow2", type=int, default=0, metavar="K",
                   help="with --check-compat: the store's volume is the compatibility volume times 2^K")
    p.add_argument("--rows", nargs="+", type=parse_row, metavar="KY,KZ")
    p.add_argument("--check-fft", metavar="VOLUME.f32")
    p.add_argument("--tolerance", type=float)
    p.add_argument("--deapodization", action="store_true")
    a = p.parse_args()
    if a.check_compat:
        check_compat(a.store, a.volume_pow2)
        return
    b, m, entries = open_store(a.store)
    for key, value in m.items():
        print(f"{key}: {value}")
    spec = rows(b, m, entries)
    print(f"{len(entries)} bricks verified; {spec.size} values, max |value| {np.abs(spec).max():.6g}")
    if a.deapodization:
        for d in range(3):
            for i, v in enumerate(deapodization(m, d)):
                print(f"deapod {d} {i} {float(v)!r}")
    if a.check_fft:
        check_fft(a.store, b, m, entries, raw_volume(a.check_fft, m), a.tolerance)
    n0, n1, n2 = m["padded"]
    for ky, kz in a.rows or []:
        assert 0 <= ky < n1 and 0 <= kz < n2, f"row ({ky}, {kz}) outside {n1}x{n2}"
        row = spec[kz, ky]
        for c in range(m["row_len"]):
            for band in range(len(m["bands"])):
                z = row[c, band]
                print(f"value {ky} {kz} {c} {band} {float(z.real)!r} {float(z.imag)!r}")


if __name__ == "__main__":
    main()

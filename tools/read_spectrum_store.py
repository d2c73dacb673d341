#!/usr/bin/env python3
"""An independent reader of spectrum stores, written from formats/spectrum.md alone (it shares
no code with crates/fvr-store): parses header, footer, index and the bincode manifest, checks
every checksum, decodes bricks (codec None; zstd when the `zstandard` module is installed),
and, with --check-compat, compares the density band of the committed compatibility store
with numpy's FFT of the same closed-form volume, deapodized for the recorded kernel.

Usage:
  tools/read_spectrum_store.py STORE.fvrs            # print the manifest, verify everything
  tools/read_spectrum_store.py --check-compat crates/fvr-store/tests/data/v1-f32.fvrs
"""
import math
import struct
import sys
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
    bands = []
    for _ in range(r.varint()):
        v = r.varint()
        if v == 0:
            bands.append(("density",))
        elif v == 1:
            bands.append(("sh", r.varint(), r.zigzag()))
        elif v == 2:
            bands.append(("moment", r.byte()))
        else:
            raise ValueError(f"unknown band variant {v}")
    m["bands"] = bands
    m["gradient"] = r.string() if r.byte() == 1 else None
    m["precision"] = ["f32", "f16"][r.varint()]
    m["shuffle"] = bool(r.byte())
    codec = r.varint()
    m["codec"] = "none" if codec == 0 else f"zstd:{r.zigzag()}"
    m["brick"] = [r.varint(), r.varint()]
    m["row_len"] = r.varint()
    m["halo"] = r.varint()
    m["transform"] = r.string()
    assert r.pos == len(b), f"manifest has {len(b) - r.pos} trailing bytes"
    return m


def crc(b):
    return zlib.crc32(b) & 0xFFFFFFFF


def open_store(path):
    b = open(path, "rb").read()
    assert b[:8] == MAGIC, "bad header magic"
    version, flags = struct.unpack_from("<II", b, 8)
    assert version == 1, f"version {version}"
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
    entries = [struct.unpack_from("<QIII", index, 24 * i) for i in range(count)]
    return b, m, entries


def unshuffle(raw, size):
    n = len(raw) // size
    return np.frombuffer(raw, np.uint8).reshape(size, n).T.copy().tobytes()


def decode_brick(b, m, entry, n_values):
    off, stored_len, raw_len, c = entry
    stored = b[off:off + stored_len]
    assert crc(stored) == c, "brick CRC"
    if m["codec"] == "none":
        raw = stored
    else:
        import zstandard  # optional

        raw = zstandard.ZstdDecompressor().decompress(stored, max_output_size=raw_len)
    assert len(raw) == raw_len
    nb = len(m["bands"])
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
    out = np.zeros((n2, n1, row_len, nb), np.complex128)
    for i, e in enumerate(entries):
        yb, zb = divmod(i, nbz)
        y0, z0 = yb * by, zb * bz
        ys, zs = range(y0, min(y0 + by, n1)), range(z0, min(z0 + bz, n2))
        z = decode_brick(b, m, e, len(ys) * len(zs) * row_len * nb)
        z = z.reshape(len(zs), len(ys), row_len, nb)
        out[z0:z0 + len(zs), y0:y0 + len(ys)] = z
    return out


def es_fourier(xi, width, beta):
    # psi_hat(xi) = W * int_0^{pi/2} exp(beta (cos t - 1)) cos(pi xi W sin t) cos t dt
    t = np.linspace(0.0, math.pi / 2, 4097)
    f = np.exp(beta * (np.cos(t) - 1)) * np.cos(math.pi * xi * width * np.sin(t)) * np.cos(t)
    w = np.ones_like(t)
    w[1:-1:2], w[2:-1:2] = 4, 2
    return width * (f * w).sum() * (t[1] - t[0]) / 3


def check_compat(path):
    b, m, entries = open_store(path)
    assert m["kernel"]["family"] == "es"
    nx, ny, nz = m["dims"]
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    vol = (np.sin(0.7 * i + 0.3 * j) * np.cos(0.5 * k) + 0.1 * ((i * j + k) % 5)).astype(
        np.float32
    ).astype(np.float64)
    n = m["padded"]
    grid = np.zeros(n)
    deap = []
    for d, nd in enumerate(m["dims"]):
        c = nd // 2
        deap.append(
            np.array([1 / es_fourier((q - c) / n[d], m["kernel"]["width"], m["kernel"]["beta"])
                      for q in range(nd)])
        )
    v = vol * deap[0][:, None, None] * deap[1][None, :, None] * deap[2][None, None, :]
    idx = [(np.arange(nd) - nd // 2) % n[d] for d, nd in enumerate(m["dims"])]
    grid[np.ix_(*idx)] = v
    F = np.fft.fftn(grid)  # [kx][ky][kz]
    spec = rows(b, m, entries)
    band = m["bands"].index(("density",))
    h = m["halo"]
    worst = 0.0
    for c in range(m["row_len"]):
        kx = (c - h) % n[0]
        got = spec[:, :, c, band]  # [kz][ky]
        want = F[kx].T  # F at (kx, ky, kz) -> [kz][ky]
        worst = max(worst, np.abs(got - want).max())
    scale = np.abs(F).max()
    print(f"{path}: density band vs numpy FFT, max |difference| / max |F| = {worst / scale:.2e}")
    assert worst / scale < 1e-5


def main():
    if sys.argv[1] == "--check-compat":
        check_compat(sys.argv[2])
        return
    b, m, entries = open_store(sys.argv[1])
    for key, value in m.items():
        print(f"{key}: {value}")
    spec = rows(b, m, entries)
    print(f"{len(entries)} bricks verified; {spec.size} values, max |value| {np.abs(spec).max():.6g}")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Independent check of an fvr OpenEXR file with the reference OpenEXR library.

Reads FILE.exr with the PyPI ``OpenEXR`` module (3.x API, ``OpenEXR.File``),
which wraps the reference C++ OpenEXR implementation, and compares it with
what fvr meant to write:

* the file has exactly one part with exactly one FLOAT channel ``Y`` (or the
  ``--channels`` listed, e.g. ``A,contour.Y,xray.Y`` of a layered file) of
  ``--width`` x ``--height`` pixels (the data window), and the
  ``--data-window`` / ``--display-window`` X,Y,W,H given;
* the ``Y`` samples equal the raw little-endian float32 file given with
  ``--expect-raw`` (row-major, top row first), and each ``--expect
  CHANNEL=FILE.f32`` channel its file, bit for bit, or within
  ``--max-abs-error`` / ``--max-rel-error`` when given (for lossy
  compressions; NaN and infinities must still match exactly);
* each ``--attr NAME=VALUE`` (or ``NAME:TYPE=VALUE``) header attribute exists
  and has that value (and OpenEXR type);
* ``--compression NAME`` (none, rle, zips, zip, piz, pxr24, b44, b44a, dwaa,
  dwab) matches the header's compression.

Attribute values are compared according to the type found in the file:
``string`` exactly; ``int`` as an integer; ``float`` after rounding VALUE to
float32; ``double`` exactly as a float64; vectors and matrices (``v2i``,
``v2f``, ``v3i``, ``v3f``, ``m33f``, ``m44f``) as comma- or space-separated
numbers, element by element after conversion to the stored element type.

Exit status: 0 when everything matches, 1 on a mismatch, 2 on a usage error
or a file that cannot be read, 3 when the OpenEXR or numpy module is missing
or too old (``pip install 'OpenEXR>=3.3' numpy``). Messages go to stderr and start with the file
name.

Example::

    python3 tools/check_exr.py out.exr --expect-raw out.f32 --width 64 \\
        --height 32 --attr fvrMode=mip --attr fvrDir:v3f=0,0.6,0.8
"""

from __future__ import annotations

import argparse
import re
import sys

try:
    import numpy as np
    import OpenEXR
except ImportError as error:  # pragma: no cover - depends on the machine
    print(
        f"check_exr: cannot import {error.name or 'OpenEXR/numpy'}: "
        "install with `pip install OpenEXR numpy`",
        file=sys.stderr,
    )
    sys.exit(3)

if not hasattr(OpenEXR, "File"):  # pragma: no cover - depends on the machine
    print(
        f"check_exr: OpenEXR {getattr(OpenEXR, '__version__', '?')} lacks the 3.x API "
        "(OpenEXR.File, new in 3.3): `pip install 'OpenEXR>=3.3' numpy`",
        file=sys.stderr,
    )
    sys.exit(3)


class Mismatch(Exception):
    """The file does not match the expectation."""


class Unreadable(Exception):
    """The file or an argument cannot be used."""


COMPRESSIONS = {
    "none": "NO_COMPRESSION",
    "uncompressed": "NO_COMPRESSION",
    "rle": "RLE_COMPRESSION",
    "zips": "ZIPS_COMPRESSION",
    "zip": "ZIP_COMPRESSION",
    "piz": "PIZ_COMPRESSION",
    "pxr24": "PXR24_COMPRESSION",
    "b44": "B44_COMPRESSION",
    "b44a": "B44A_COMPRESSION",
    "dwaa": "DWAA_COMPRESSION",
    "dwab": "DWAB_COMPRESSION",
}


def exr_type(value) -> str:
    """The OpenEXR type name of a header value as the Python bindings return it."""
    # The 3.x bindings return: str for string, int for int, float for float,
    # a float64 array of shape (1,) for double, int32/float32/float64 arrays
    # of shape (2,)/(3,) for v2i/v2f/v2d/v3i/v3f/v3d and (3, 3)/(4, 4) arrays
    # for m33f/m44f/m33d/m44d.
    if isinstance(value, str):
        return "string"
    if isinstance(value, int) and not isinstance(value, bool):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, np.ndarray):
        suffix = {np.dtype(np.int32): "i", np.dtype(np.float32): "f",
                  np.dtype(np.float64): "d"}.get(value.dtype)
        if value.shape == (1,) and suffix == "d":
            return "double"
        if suffix and value.ndim == 1 and value.shape[0] in (2, 3):
            return f"v{value.shape[0]}{suffix}"
        if suffix in ("f", "d") and value.shape in ((3, 3), (4, 4)):
            return f"m{value.shape[0]}{value.shape[0]}{suffix}"
    return type(value).__name__


def parse_numbers(text: str) -> list[str]:
    parts = [p for p in re.split(r"[\s,()\[\]]+", text) if p]
    if not parts:
        raise Unreadable(f"no numbers in {text!r}")
    return parts


def check_attribute(header: dict, spec: str) -> None:
    if "=" not in spec:
        raise Unreadable(f"--attr {spec!r} is not NAME=VALUE or NAME:TYPE=VALUE")
    key, expected = spec.split("=", 1)
    name, _, want_type = key.partition(":")
    if name not in header:
        raise Mismatch(
            f"attribute {name!r} is missing (header has: {', '.join(sorted(header))})"
        )
    actual = header[name]
    actual_type = exr_type(actual)
    if want_type and want_type != actual_type:
        raise Mismatch(f"attribute {name!r} has type {actual_type}, expected {want_type}")

    try:
        if actual_type == "string":
            ok = actual == expected
        elif actual_type == "int":
            ok = actual == int(expected, 0)
        elif actual_type == "float":
            ok = np.float32(actual) == np.float32(float(expected))
        elif isinstance(actual, np.ndarray):
            numbers = parse_numbers(expected)
            if actual.dtype.kind == "i":
                want = np.array([int(n, 0) for n in numbers], dtype=actual.dtype)
            else:
                want = np.array([float(n) for n in numbers], dtype=actual.dtype)
            flat = actual.reshape(-1)
            ok = want.shape == flat.shape and bool(np.array_equal(want, flat, equal_nan=True))
        else:
            ok = str(actual) == expected
    except ValueError as error:
        raise Unreadable(f"--attr {spec!r}: {error}") from None
    if not ok:
        shown = actual.tolist() if isinstance(actual, np.ndarray) else actual
        raise Mismatch(
            f"attribute {name!r} ({actual_type}) is {shown!r}, expected {expected!r}"
        )


def describe(value: np.float32) -> str:
    return f"{float(value)!r} (0x{int(np.float32(value).view(np.uint32)):08x})"


def compare_pixels(got: np.ndarray, want: np.ndarray, max_abs: float, max_rel: float,
                   name: str = "Y") -> None:
    got_bits = got.view(np.uint32)
    want_bits = want.view(np.uint32)
    if max_abs == 0.0 and max_rel == 0.0:
        bad = got_bits != want_bits
        what = "bit-exact"
    else:
        special = ~np.isfinite(want) | ~np.isfinite(got)
        with np.errstate(invalid="ignore", over="ignore"):
            err = np.abs(got.astype(np.float64) - want.astype(np.float64))
            limit = max_abs + max_rel * np.abs(want.astype(np.float64))
        bad = np.where(special, ~((got == want) | (np.isnan(got) & np.isnan(want))), err > limit)
        what = f"within abs {max_abs:g} + rel {max_rel:g}"
    count = int(np.count_nonzero(bad))
    if count:
        y, x = (int(i) for i in np.argwhere(bad)[0])
        raise Mismatch(
            f"{name} differs ({what}) at {count} of {bad.size} pixels; first at x={x}, y={y}: "
            f"got {describe(got[y, x])}, expected {describe(want[y, x])}"
        )


def check(args: argparse.Namespace) -> None:
    try:
        exr = OpenEXR.File(args.file)
    except Exception as error:  # the bindings raise plain Exceptions
        raise Unreadable(f"OpenEXR cannot read the file: {error}") from None

    parts = exr.parts
    if len(parts) != 1:
        raise Mismatch(f"file has {len(parts)} parts, expected 1")
    header = exr.header()
    channels = exr.channels()
    wanted_channels = sorted(args.channels.split(","))
    if sorted(channels) != wanted_channels:
        raise Mismatch(f"channels are {sorted(channels)}, expected exactly {wanted_channels}")
    for name, channel in channels.items():
        pixels = channel.pixels
        if pixels.dtype != np.float32:
            raise Mismatch(f"channel {name} has samples of type {pixels.dtype}, expected float32")
        if pixels.shape != (args.height, args.width):
            raise Mismatch(
                f"channel {name} is {pixels.shape[1]}x{pixels.shape[0]} (width x height), "
                f"expected {args.width}x{args.height}"
            )
    for flag, key, want in (
        ("--data-window", "dataWindow", args.data_window),
        ("--display-window", "displayWindow", args.display_window),
    ):
        if want is None:
            continue
        x, y, w, h = (int(v) for v in parse_numbers(want))
        got = [int(v) for v in np.asarray(header[key], dtype=np.int64).ravel()]
        if got != [x, y, x + w - 1, y + h - 1]:
            raise Mismatch(f"{key} is {got} (xmin, ymin, xmax, ymax), expected {flag} {want}")

    if args.compression is not None:
        wanted = COMPRESSIONS.get(args.compression.lower())
        if wanted is None:
            raise Unreadable(f"unknown --compression {args.compression!r}")
        actual = getattr(header.get("compression"), "name", str(header.get("compression")))
        if actual != wanted:
            raise Mismatch(f"compression is {actual}, expected {wanted}")

    expected = list(args.expect)
    if args.expect_raw is not None:
        expected.append(f"Y={args.expect_raw}")
    for spec in expected:
        name, sep, path = spec.partition("=")
        if not sep or name not in channels:
            raise Unreadable(f"--expect {spec!r}: expected CHANNEL=FILE.f32 of a channel found")
        try:
            raw = np.fromfile(path, dtype="<f4")
        except OSError as error:
            raise Unreadable(f"cannot read {path}: {error}") from None
        if raw.size != args.width * args.height:
            raise Unreadable(
                f"{path} has {raw.size} float32 values, "
                f"expected {args.width}x{args.height} = {args.width * args.height}"
            )
        want = raw.astype(np.float32).reshape(args.height, args.width)
        got = np.ascontiguousarray(channels[name].pixels)
        compare_pixels(got, want, args.max_abs_error, args.max_rel_error, name)

    for spec in args.attr:
        check_attribute(header, spec)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Check an fvr OpenEXR file with the reference OpenEXR library.",
        epilog="Exit status: 0 match, 1 mismatch, 2 unreadable/usage, 3 module missing.",
    )
    parser.add_argument("file", help="the .exr file")
    parser.add_argument("--expect-raw", metavar="FILE.f32",
                        help="raw little-endian float32 samples, row-major, top row first")
    parser.add_argument("--width", type=int, required=True)
    parser.add_argument("--height", type=int, required=True)
    parser.add_argument("--attr", action="append", default=[], metavar="NAME[:TYPE]=VALUE",
                        help="expected header attribute (repeatable)")
    parser.add_argument("--compression", metavar="NAME", help="expected compression")
    parser.add_argument("--channels", default="Y", metavar="A,B,...",
                        help="the exact set of channels expected (default: Y)")
    parser.add_argument("--expect", action="append", default=[], metavar="CHANNEL=FILE.f32",
                        help="a channel's expected raw samples (repeatable)")
    parser.add_argument("--data-window", metavar="X,Y,W,H", help="expected data window")
    parser.add_argument("--display-window", metavar="X,Y,W,H",
                        help="expected display window")
    parser.add_argument("--max-abs-error", type=float, default=0.0,
                        help="allowed absolute error (default 0: bit-exact)")
    parser.add_argument("--max-rel-error", type=float, default=0.0,
                        help="allowed error relative to |expected| (default 0: bit-exact)")
    args = parser.parse_args(argv)
    if args.width < 1 or args.height < 1:
        parser.error("--width and --height must be at least 1")

    try:
        check(args)
    except Mismatch as error:
        print(f"check_exr: {args.file}: MISMATCH: {error}", file=sys.stderr)
        return 1
    except Unreadable as error:
        print(f"check_exr: {args.file}: ERROR: {error}", file=sys.stderr)
        return 2
    print(f"check_exr: {args.file}: OK ({args.width}x{args.height}, "
          f"{len(args.attr)} attribute(s) checked)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

//! NRRD reader and writer.

mod common;

use std::fs;

use common::*;
use fvr_volume::{nrrd, Endian, ScalarType, Space, Volume, VolumeError};

const LE: Endian = Endian::Little;
const BE: Endian = Endian::Big;

fn endian_name(e: Endian) -> &'static str {
    match e {
        Endian::Little => "little",
        Endian::Big => "big",
    }
}

/// Every NRRD spelling of every scalar type.
const TYPE_NAMES: &[(&str, ScalarType)] = &[
    ("signed char", ScalarType::I8),
    ("int8", ScalarType::I8),
    ("int8_t", ScalarType::I8),
    ("uchar", ScalarType::U8),
    ("unsigned char", ScalarType::U8),
    ("uint8", ScalarType::U8),
    ("uint8_t", ScalarType::U8),
    ("short", ScalarType::I16),
    ("short int", ScalarType::I16),
    ("signed short", ScalarType::I16),
    ("signed short int", ScalarType::I16),
    ("int16", ScalarType::I16),
    ("int16_t", ScalarType::I16),
    ("ushort", ScalarType::U16),
    ("unsigned short", ScalarType::U16),
    ("unsigned short int", ScalarType::U16),
    ("uint16", ScalarType::U16),
    ("uint16_t", ScalarType::U16),
    ("int", ScalarType::I32),
    ("signed int", ScalarType::I32),
    ("int32", ScalarType::I32),
    ("int32_t", ScalarType::I32),
    ("uint", ScalarType::U32),
    ("unsigned int", ScalarType::U32),
    ("uint32", ScalarType::U32),
    ("uint32_t", ScalarType::U32),
    ("longlong", ScalarType::I64),
    ("long long", ScalarType::I64),
    ("long long int", ScalarType::I64),
    ("signed long long", ScalarType::I64),
    ("signed long long int", ScalarType::I64),
    ("int64", ScalarType::I64),
    ("int64_t", ScalarType::I64),
    ("ulonglong", ScalarType::U64),
    ("unsigned long long", ScalarType::U64),
    ("unsigned long long int", ScalarType::U64),
    ("uint64", ScalarType::U64),
    ("uint64_t", ScalarType::U64),
    ("float", ScalarType::F32),
    ("double", ScalarType::F64),
];

fn header(ty: &str, sizes: &str, extra: &str) -> String {
    let dim = sizes.split_whitespace().count();
    format!("NRRD0004\ntype: {ty}\ndimension: {dim}\nsizes: {sizes}\n{extra}")
}

fn odd_volume() -> Volume {
    Volume::from_fn([5, 3, 7], [0.5, 1.25, 3.0], |i, j, k| {
        (i as f32 * 1.5 - j as f32 * 7.25 + k as f32 * k as f32) / 3.0
    })
    .unwrap()
}

#[test]
fn write_then_read_round_trips_odd_sizes() {
    let t = TempDir::new("nrrd-rt");
    for (n, dims) in [[5, 3, 7], [1, 1, 1], [2, 9, 1], [11, 1, 4]]
        .iter()
        .enumerate()
    {
        let vol = Volume::from_fn(*dims, [0.3, 1.0 / 3.0, 7.0], |i, j, k| {
            (i * 31 + j * 7 + k) as f32 * 0.1 - 2.0
        })
        .unwrap();
        let p = t.join(format!("v{n}.nrrd"));
        nrrd::write(&p, &vol).unwrap();
        let scan = nrrd::read(&p).unwrap();
        assert_eq!(scan.volume, vol);
        assert_eq!(scan.scalar_type, ScalarType::F32);
        assert_eq!(scan.space, Space::Unknown);
        assert_eq!(scan.into_lps().unwrap(), vol);
    }
    // No temporary file is left behind.
    assert!(
        t.listing().iter().all(|f| !f.contains(".tmp-")),
        "{:?}",
        t.listing()
    );
}

#[test]
fn written_file_has_the_promised_layout() {
    let t = TempDir::new("nrrd-layout");
    let vol = odd_volume();
    let p = t.join("v.nrrd");
    nrrd::write(&p, &vol).unwrap();
    let bytes = fs::read(&p).unwrap();
    let end = bytes.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
    let head = String::from_utf8(bytes[..end].to_vec()).unwrap();
    assert!(head.starts_with("NRRD0004\n"));
    for field in [
        "type: float\n",
        "encoding: raw\n",
        "endian: little\n",
        "dimension: 3\n",
        "sizes: 5 3 7\n",
        "spacings: 0.5 1.25 3\n",
    ] {
        assert!(head.contains(field), "missing {field:?} in {head}");
    }
    assert_eq!(&bytes[end..], f32_le(vol.data()).as_slice());
}

#[test]
fn write_is_atomic_and_cleans_up() {
    let t = TempDir::new("nrrd-atomic");
    let vol = odd_volume();
    // Overwriting replaces the file whole.
    let p = t.join("v.nrrd");
    fs::write(&p, b"old").unwrap();
    nrrd::write(&p, &vol).unwrap();
    assert_eq!(nrrd::read(&p).unwrap().volume, vol);
    // Writing into a missing folder fails with an I/O error and leaves nothing.
    let bad = t.join("missing/v.nrrd");
    assert!(matches!(
        nrrd::write(&bad, &vol),
        Err(VolumeError::Io { .. })
    ));
    // Writing over a directory fails at the rename: the temporary file must be removed.
    let d = t.join("dir.nrrd");
    fs::create_dir(&d).unwrap();
    fs::write(d.join("keep"), b"x").unwrap();
    assert!(matches!(nrrd::write(&d, &vol), Err(VolumeError::Io { .. })));
    assert_eq!(t.listing(), vec!["dir.nrrd", "v.nrrd"]);
}

#[test]
fn every_type_name_and_both_endians() {
    let t = TempDir::new("nrrd-types");
    let sizes = "3 2 2";
    for &(name, ty) in TYPE_NAMES {
        for e in [LE, BE] {
            let vals = test_values(ty, 12);
            let h = header(
                name,
                sizes,
                &format!("endian: {}\nencoding: raw\n\n", endian_name(e)),
            );
            let p = t.write("t.nrrd", &cat(&[h.as_bytes(), &encode(ty, e, &vals)]));
            let scan = nrrd::read(&p).unwrap_or_else(|err| panic!("{name} {e}: {err}"));
            assert_eq!(scan.scalar_type, ty, "{name}");
            assert_eq!(scan.type_name, name);
            assert_scan(&scan, [3, 2, 2], &expected(&vals));
        }
    }
}

#[test]
fn gzip_every_type_both_endians() {
    let t = TempDir::new("nrrd-gzip");
    for ty in ScalarType::ALL {
        for (e, enc) in [(LE, "gzip"), (BE, "gz")] {
            let vals = test_values(ty, 4 * 3 * 5);
            let h = header(
                ty_nrrd(ty),
                "4 3 5",
                &format!("endian: {}\nencoding: {enc}\n\n", endian_name(e)),
            );
            let p = t.write(
                "g.nrrd",
                &cat(&[h.as_bytes(), &gzip(&encode(ty, e, &vals))]),
            );
            let scan = nrrd::read(&p).unwrap();
            assert_scan(&scan, [4, 3, 5], &expected(&vals));
        }
    }
}

fn ty_nrrd(ty: ScalarType) -> &'static str {
    match ty {
        ScalarType::U8 => "uchar",
        ScalarType::I8 => "signed char",
        ScalarType::I16 => "short",
        ScalarType::U16 => "ushort",
        ScalarType::I32 => "int",
        ScalarType::U32 => "uint",
        ScalarType::I64 => "int64",
        ScalarType::U64 => "uint64",
        ScalarType::F32 => "float",
        ScalarType::F64 => "double",
    }
}

#[test]
fn text_and_hex_encodings() {
    let t = TempDir::new("nrrd-text");
    let h = header("short", "3 2 1", "encoding: ascii\n\n");
    let p = t.write("a.nrrd", format!("{h}1 -2 3\n4,5\t-32768\n").as_bytes());
    assert_scan(
        &nrrd::read(&p).unwrap(),
        [3, 2, 1],
        &[1.0, -2.0, 3.0, 4.0, 5.0, -32768.0],
    );
    let h = header("float", "2 2 1", "encoding: text\n\n");
    let p = t.write("b.nrrd", format!("{h}0.5 1e3\n-inf nan").as_bytes());
    let s = nrrd::read(&p).unwrap();
    assert_eq!(&s.volume.data()[..3], &[0.5, 1000.0, f32::NEG_INFINITY]);
    assert!(s.volume.data()[3].is_nan());
    let h = header("ushort", "2 1 1", "endian: big\nencoding: hex\n\n");
    let p = t.write("c.nrrd", format!("{h}01 02\nFF\nfe\n").as_bytes());
    assert_scan(&nrrd::read(&p).unwrap(), [2, 1, 1], &[258.0, 65534.0]);
    // Short text data.
    let h = header("short", "3 2 1", "encoding: ascii\n\n");
    let p = t.write("d.nrrd", format!("{h}1 2 3 4\n").as_bytes());
    expect_format(nrrd::read(&p), &p, "numbers");
    let p = t.write("e.nrrd", format!("{h}1 2 x 4 5 6\n").as_bytes());
    expect_format(nrrd::read(&p), &p, "not a number");
}

#[test]
fn detached_single_file_relative_and_absolute() {
    let t = TempDir::new("nrrd-detached");
    let vals = test_values(ScalarType::I16, 24);
    fs::create_dir(t.join("sub")).unwrap();
    t.write("sub/d.raw", &encode(ScalarType::I16, BE, &vals));
    let h = header(
        "int16",
        "4 3 2",
        "endian: big\nencoding: raw\ndata file: sub/d.raw\n",
    );
    let p = t.write("a.nhdr", h.as_bytes());
    let scan = nrrd::read(&p).unwrap();
    assert_scan(&scan, [4, 3, 2], &expected(&vals));
    assert_eq!(scan.files, vec![p.clone(), t.join("sub/d.raw")]);
    let abs = t.join("sub/d.raw");
    let h = header(
        "int16",
        "4 3 2",
        &format!(
            "endian: big\nencoding: raw\ndatafile: {}\n\n",
            abs.display()
        ),
    );
    let p = t.write("b.nhdr", h.as_bytes());
    assert_scan(&nrrd::read(&p).unwrap(), [4, 3, 2], &expected(&vals));
    // Through open() and with gzip data.
    t.write("d.raw.gz", &gzip(&encode(ScalarType::I16, LE, &vals)));
    let h = header(
        "int16",
        "4 3 2",
        "endian: little\nencoding: gzip\ndata file: ./d.raw.gz\n",
    );
    let p = t.write("c.nhdr", h.as_bytes());
    assert_scan(&fvr_volume::open(&p).unwrap(), [4, 3, 2], &expected(&vals));
}

#[test]
fn detached_list_and_pattern_forms() {
    let t = TempDir::new("nrrd-list");
    let ty = ScalarType::U16;
    let vals = test_values(ty, 3 * 2 * 4);
    let slice = |k: usize| encode(ty, LE, &vals[k * 6..(k + 1) * 6]);
    for k in 0..4 {
        t.write(&format!("s{k}.raw"), &slice(k));
        t.write(&format!("slice{:03}.raw", k + 1), &slice(k));
        t.write(&format!("r{}.raw", 3 - k), &slice(k));
    }
    let base = "endian: little\nencoding: raw\n";
    // LIST, default split.
    let h = header(
        "ushort",
        "3 2 4",
        &format!("{base}data file: LIST\ns0.raw\ns1.raw\ns2.raw\ns3.raw\n"),
    );
    let p = t.write("a.nhdr", h.as_bytes());
    let scan = nrrd::read(&p).unwrap();
    assert_scan(&scan, [3, 2, 4], &expected(&vals));
    assert_eq!(scan.files.len(), 5);
    // LIST with subdim 2 and a trailing blank line.
    let h = header(
        "ushort",
        "3 2 4",
        &format!("{base}data file: LIST 2\ns0.raw\ns1.raw\ns2.raw\ns3.raw\n\n"),
    );
    let p = t.write("b.nhdr", h.as_bytes());
    assert_scan(&nrrd::read(&p).unwrap(), [3, 2, 4], &expected(&vals));
    // LIST whose subdim does not fit the files.
    let h = header(
        "ushort",
        "3 2 4",
        &format!("{base}data file: LIST 3\ns0.raw\ns1.raw\n"),
    );
    let p = t.write("c.nhdr", h.as_bytes());
    expect_format(nrrd::read(&p), &p, "data files");
    // Format string, ascending.
    let h = header(
        "ushort",
        "3 2 4",
        &format!("{base}data file: slice%03d.raw 1 4 1\n"),
    );
    let p = t.write("d.nhdr", h.as_bytes());
    assert_scan(&nrrd::read(&p).unwrap(), [3, 2, 4], &expected(&vals));
    // Format string, descending, with subdim.
    let h = header(
        "ushort",
        "3 2 4",
        &format!("{base}data file: r%d.raw 3 0 -1 2\n"),
    );
    let p = t.write("e.nhdr", h.as_bytes());
    assert_scan(&nrrd::read(&p).unwrap(), [3, 2, 4], &expected(&vals));
    // Two slices per file.
    t.write("pair0.raw", &cat(&[&slice(0), &slice(1)]));
    t.write("pair1.raw", &cat(&[&slice(2), &slice(3)]));
    let h = header(
        "ushort",
        "3 2 4",
        &format!("{base}data file: pair%d.raw 0 1 1\n"),
    );
    let p = t.write("f.nhdr", h.as_bytes());
    assert_scan(&nrrd::read(&p).unwrap(), [3, 2, 4], &expected(&vals));
    // A missing file in the list.
    let h = header(
        "ushort",
        "3 2 4",
        &format!("{base}data file: slice%03d.raw 2 5 1\n"),
    );
    let p = t.write("g.nhdr", h.as_bytes());
    expect_format(nrrd::read(&p), &t.join("slice005.raw"), "cannot open");
    // LIST with nothing after it.
    let h = header("ushort", "3 2 4", &format!("{base}data file: LIST\n"));
    let p = t.write("h.nhdr", h.as_bytes());
    expect_format(nrrd::read(&p), &p, "LIST");
    // A pattern promising absurdly many files.
    let h = header(
        "ushort",
        "3 2 4",
        &format!("{base}data file: s%d.raw 0 1000000000 1\n"),
    );
    let p = t.write("i.nhdr", h.as_bytes());
    expect_format(bounded(|| nrrd::read(&p)), &p, "files");
}

#[test]
fn line_skip_and_byte_skip() {
    let t = TempDir::new("nrrd-skip");
    let ty = ScalarType::I32;
    let vals = test_values(ty, 2 * 3 * 2);
    let data = encode(ty, BE, &vals);
    let junk_lines = b"P5 junk\n# more junk\n\n";
    let junk_bytes = b"0123456789";
    // Detached, both skips.
    t.write("d.raw", &cat(&[junk_lines, junk_bytes, &data]));
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: raw\ndata file: d.raw\nline skip: 3\nbyte skip: 10\n",
    );
    let p = t.write("a.nhdr", h.as_bytes());
    assert_scan(&nrrd::read(&p).unwrap(), [2, 3, 2], &expected(&vals));
    // byte skip -1: the data are the last bytes of the file.
    t.write("e.raw", &cat(&[b"whatever header of any length", &data]));
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: raw\ndata file: e.raw\nbyte skip: -1\n",
    );
    let p = t.write("b.nhdr", h.as_bytes());
    assert_scan(&nrrd::read(&p).unwrap(), [2, 3, 2], &expected(&vals));
    // Attached with byte skip, and attached with byte skip -1.
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: raw\nbyte skip: 4\n\n",
    );
    let p = t.write("c.nrrd", &cat(&[h.as_bytes(), b"JUNK", &data]));
    assert_scan(&nrrd::read(&p).unwrap(), [2, 3, 2], &expected(&vals));
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: raw\nbyte skip: -1\n\n",
    );
    let p = t.write("d.nrrd", &cat(&[h.as_bytes(), b"JUNKJUNK", &data]));
    assert_scan(&nrrd::read(&p).unwrap(), [2, 3, 2], &expected(&vals));
    // gzip: line skip on the stored bytes, byte skip on the decompressed bytes.
    t.write(
        "g.raw.gz",
        &cat(&[b"text line\n", &gzip(&cat(&[b"SKIP", &data]))]),
    );
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: gzip\ndata file: g.raw.gz\nline skip: 1\nbyte skip: 4\n",
    );
    let p = t.write("e.nhdr", h.as_bytes());
    assert_scan(&nrrd::read(&p).unwrap(), [2, 3, 2], &expected(&vals));
    // byte skip -1 is for raw data only.
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: gzip\ndata file: g.raw.gz\nbyte skip: -1\n",
    );
    let p = t.write("f.nhdr", h.as_bytes());
    expect_format(nrrd::read(&p), &t.join("g.raw.gz"), "byte skip -1");
    // Other negative skips, and skips past the end.
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: raw\ndata file: d.raw\nbyte skip: -2\n",
    );
    let p = t.write("g.nhdr", h.as_bytes());
    expect_format(nrrd::read(&p), &p, "byte skip");
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: raw\ndata file: d.raw\nline skip: 9\n",
    );
    let p = t.write("h.nhdr", h.as_bytes());
    expect_format(nrrd::read(&p), &t.join("d.raw"), "line skip");
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: raw\ndata file: d.raw\nbyte skip: 100\n",
    );
    let p = t.write("i.nhdr", h.as_bytes());
    expect_format(nrrd::read(&p), &t.join("d.raw"), "bytes");
    // byte skip -1 on a file too small.
    t.write("tiny.raw", &data[..20]);
    let h = header(
        "int",
        "2 3 2",
        "endian: big\nencoding: raw\ndata file: tiny.raw\nbyte skip: -1\n",
    );
    let p = t.write("j.nhdr", h.as_bytes());
    expect_format(nrrd::read(&p), &t.join("tiny.raw"), "bytes");
}

#[test]
fn comments_key_values_crlf_and_unknown_fields() {
    let t = TempDir::new("nrrd-misc");
    let vals = test_values(ScalarType::U8, 8);
    let h = "NRRD0005\r\n# a comment\r\ntype: uint8\r\ndimension: 3\r\nDICOM_0008_0060:=CT\r\n\
             key with spaces:=value: with colons\r\nsizes: 2 2 2\r\ncontent: test data\r\n\
             sample units: HU\r\nthicknesses: 1 1 1\r\ncenters: cell cell cell\r\n\
             labels: \"x\" \"y\" \"z\"\r\nencoding: raw\r\nmin: 0\r\nmax: 255\r\n\r\n";
    let p = t.write(
        "a.nrrd",
        &cat(&[h.as_bytes(), &encode(ScalarType::U8, LE, &vals)]),
    );
    let scan = nrrd::read(&p).unwrap();
    assert_scan(&scan, [2, 2, 2], &expected(&vals));
    assert!(scan
        .fields
        .iter()
        .any(|(k, v)| k == "content" && v == "test data"));
}

#[test]
fn orientation_fields() {
    let t = TempDir::new("nrrd-orient");
    let vals = test_values(ScalarType::F32, 24);
    let bytes = encode(ScalarType::F32, LE, &vals);
    let h = header(
        "float",
        "4 3 2",
        "endian: little\nencoding: raw\nspace: right-anterior-superior\n\
         space directions: (0,1.5,0) ( -2 , 0 , 0 ) (0,0,0.75)\n\
         space origin: (10,-20.5,30)\nkinds: domain domain domain\n\n",
    );
    let p = t.write("a.nrrd", &cat(&[h.as_bytes(), &bytes]));
    let scan = nrrd::read(&p).unwrap();
    assert_eq!(scan.space, Space::RAS);
    assert_eq!(scan.volume.spacing(), [1.5, 2.0, 0.75]);
    assert_eq!(
        scan.index_to_world,
        [[0.0, -2.0, 0.0], [1.5, 0.0, 0.0], [0.0, 0.0, 0.75]]
    );
    assert_eq!(scan.origin, [10.0, -20.5, 30.0]);
    // In LPS: index 0 runs along RAS +y = Anterior → LPS −y (flipped); index 1 along RAS −x =
    // Left → LPS +x.
    let map = scan.lps_mapping().unwrap();
    assert_eq!(map.source_axis, [1, 0, 2]);
    assert_eq!(map.flipped, [false, true, false]);
    let lps = scan.to_lps().unwrap();
    assert_eq!(lps.dims(), [3, 4, 2]);
    assert_eq!(lps.spacing(), [2.0, 1.5, 0.75]);
    for k in 0..2 {
        for j in 0..4 {
            for i in 0..3 {
                assert_eq!(lps.get(i, j, k), scan.volume.get(3 - j, i, k));
            }
        }
    }
    // Short names and the other frames.
    for (name, sp) in [
        ("LPS", Space::LPS),
        ("RAS", Space::RAS),
        (
            "left-anterior-superior",
            Space::from_letters("LAS").unwrap(),
        ),
        ("scanner-xyz", Space::Other("scanner-xyz".into())),
        ("3D-right-handed", Space::Other("3d-right-handed".into())),
    ] {
        let h = header(
            "float",
            "4 3 2",
            &format!("endian: little\nencoding: raw\nspace: {name}\nspace directions: (1,0,0) (0,1,0) (0,0,1)\n\n"),
        );
        let p = t.write("b.nrrd", &cat(&[h.as_bytes(), &bytes]));
        assert_eq!(nrrd::read(&p).unwrap().space, sp, "{name}");
    }
    // space dimension instead of space.
    let h = header("float", "4 3 2", "endian: little\nencoding: raw\nspace dimension: 3\nspace directions: (1,0,0) (0,2,0) (0,0,3)\n\n");
    let p = t.write("c.nrrd", &cat(&[h.as_bytes(), &bytes]));
    assert_eq!(nrrd::read(&p).unwrap().volume.spacing(), [1.0, 2.0, 3.0]);
    // Negative spacings reverse the axis.
    let h = header(
        "float",
        "4 3 2",
        "endian: little\nencoding: raw\nspacings: 1 -2 nan\n\n",
    );
    let p = t.write("d.nrrd", &cat(&[h.as_bytes(), &bytes]));
    let scan = nrrd::read(&p).unwrap();
    assert_eq!(scan.volume.spacing(), [1.0, 2.0, 1.0]);
    assert_eq!(scan.lps_mapping().unwrap().flipped, [false, true, false]);
}

#[test]
fn slices_and_four_dimensional_files() {
    let t = TempDir::new("nrrd-dims");
    let vals = test_values(ScalarType::U8, 12);
    let bytes = encode(ScalarType::U8, LE, &vals);
    // 2-D: one slice, third axis of size 1 and the smaller in-plane spacing.
    let h = header("uchar", "4 3", "encoding: raw\nspacings: 0.5 0.8\n\n");
    let p = t.write("a.nrrd", &cat(&[h.as_bytes(), &bytes]));
    let scan = nrrd::read(&p).unwrap();
    assert_scan(&scan, [4, 3, 1], &expected(&vals));
    assert_eq!(scan.volume.spacing(), [0.5, 0.8, 0.5]);
    // 2-D with space directions (space dimension 2).
    let h = header(
        "uchar",
        "4 3",
        "encoding: raw\nspace dimension: 2\nspace directions: (0,1) (1,0)\n\n",
    );
    let p = t.write("b.nrrd", &cat(&[h.as_bytes(), &bytes]));
    let scan = nrrd::read(&p).unwrap();
    assert_eq!(scan.volume.dims(), [4, 3, 1]);
    assert_eq!(scan.axis_step(2), [0.0, 0.0, -1.0]);
    // 4-D with a non-spatial axis of size 1 (first axis: a one-component "vector").
    let h = header(
        "uchar",
        "1 4 3 1",
        "encoding: raw\nspace: LPS\nspace directions: none (1,0,0) (0,1,0) (0,0,2)\nkinds: vector domain domain domain\n\n",
    );
    let p = t.write("c.nrrd", &cat(&[h.as_bytes(), &bytes]));
    let scan = nrrd::read(&p).unwrap();
    assert_scan(&scan, [4, 3, 1], &expected(&vals));
    assert_eq!(scan.volume.spacing(), [1.0, 1.0, 2.0]);
    // 4-D with a trailing list axis of size 1 (kinds only).
    let h = header(
        "uchar",
        "2 3 2 1",
        "encoding: raw\nkinds: domain domain domain list\n\n",
    );
    let p = t.write("d.nrrd", &cat(&[h.as_bytes(), &bytes]));
    assert_scan(&nrrd::read(&p).unwrap(), [2, 3, 2], &expected(&vals));
    // 4-D, no kinds, a size-1 axis among the first three.
    let h = header("uchar", "2 1 3 2", "encoding: raw\n\n");
    let p = t.write("e.nrrd", &cat(&[h.as_bytes(), &bytes]));
    assert_scan(&nrrd::read(&p).unwrap(), [2, 3, 2], &expected(&vals));
    // 3-D with a spatial axis of size 1 stays 3-D.
    let h = header("uchar", "4 1 3", "encoding: raw\n\n");
    let p = t.write("f.nrrd", &cat(&[h.as_bytes(), &bytes]));
    assert_scan(&nrrd::read(&p).unwrap(), [4, 1, 3], &expected(&vals));
    // Refused: a non-spatial axis with several samples, 4-D without a size-1 axis, 5-D, 1-D.
    let h = header(
        "uchar",
        "3 2 2",
        "encoding: raw\nkinds: RGB-color domain domain\n\n",
    );
    let p = t.write("g.nrrd", &cat(&[h.as_bytes(), &bytes]));
    expect_format(nrrd::read(&p), &p, "not spatial");
    let h = header(
        "uchar",
        "3 2 2",
        "encoding: raw\nspace: LPS\nspace directions: none (1,0,0) (0,1,0)\n\n",
    );
    let p = t.write("h.nrrd", &cat(&[h.as_bytes(), &bytes]));
    expect_format(nrrd::read(&p), &p, "not spatial");
    let h = header("uchar", "3 2 2 2", "encoding: raw\n\n");
    let p = t.write("i.nrrd", &cat(&[h.as_bytes(), &bytes, &bytes]));
    expect_format(nrrd::read(&p), &p, "size 1");
    let h = header("uchar", "3 2 2 1 1", "encoding: raw\n\n");
    let p = t.write("j.nrrd", &cat(&[h.as_bytes(), &bytes]));
    expect_format(nrrd::read(&p), &p, "dimension 5");
    let h = header("uchar", "12", "encoding: raw\n\n");
    let p = t.write("k.nrrd", &cat(&[h.as_bytes(), &bytes]));
    expect_format(nrrd::read(&p), &p, "dimension 1");
}

#[test]
fn hostile_headers_are_format_errors() {
    let t = TempDir::new("nrrd-hostile");
    let vals = test_values(ScalarType::I16, 24);
    let data = encode(ScalarType::I16, LE, &vals);
    let ok = "endian: little\nencoding: raw\n\n";
    let case = |name: &str, head: String, body: &[u8], needle: &str| {
        let p = t.write(name, &cat(&[head.as_bytes(), body]));
        expect_format(bounded(|| nrrd::read(&p)), &p, needle);
    };
    // Sizes claiming more bytes than the file holds.
    case("short.nrrd", header("short", "4 3 3", ok), &data, "bytes");
    case(
        "short1.nrrd",
        header("short", "4 3 2", ok),
        &data[..47],
        "bytes",
    );
    // Huge claims fail fast without allocating.
    case(
        "huge1.nrrd",
        header("short", "10000 10000 10000", ok),
        &data,
        "more than the limit",
    );
    case(
        "huge2.nrrd",
        header("short", "1000000000 1000000000 1000000000", ok),
        &data,
        "overflow",
    );
    case(
        "huge3.nrrd",
        header("short", "18446744073709551615 2 2", ok),
        &data,
        "overflow",
    );
    case(
        "huge4.nrrd",
        header("short", "2000 2000 2000", ok),
        &data,
        "bytes",
    );
    case(
        "huge5.nrrd",
        header(
            "short",
            "2000 2000 2000",
            "endian: little\nencoding: gzip\n\n",
        ),
        &gzip(&data),
        "compressed data",
    );
    case(
        "huge6.nrrd",
        header(
            "short",
            "2000 2000 2000",
            "endian: little\nencoding: ascii\n\n",
        ),
        b"1 2 3",
        "text",
    );
    // Bad sizes.
    case("zero.nrrd", header("short", "4 0 2", ok), &data, "positive");
    case("neg.nrrd", header("short", "4 -3 2", ok), &data, "positive");
    case("word.nrrd", header("short", "4 x 2", ok), &data, "positive");
    case(
        "count.nrrd",
        "NRRD0004\ntype: short\ndimension: 3\nsizes: 4 6\nendian: little\nencoding: raw\n\n".into(),
        &data,
        "sizes",
    );
    case(
        "nosizes.nrrd",
        "NRRD0004\ntype: short\ndimension: 3\nendian: little\nencoding: raw\n\n".into(),
        &data,
        "sizes",
    );
    case(
        "notype.nrrd",
        "NRRD0004\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: raw\n\n".into(),
        &data,
        "type",
    );
    case(
        "nodim.nrrd",
        "NRRD0004\ntype: short\nsizes: 4 3 2\nendian: little\nencoding: raw\n\n".into(),
        &data,
        "dimension",
    );
    case(
        "noenc.nrrd",
        "NRRD0004\ntype: short\ndimension: 3\nsizes: 4 3 2\nendian: little\n\n".into(),
        &data,
        "encoding",
    );
    case(
        "noendian.nrrd",
        header("short", "4 3 2", "encoding: raw\n\n"),
        &data,
        "endian",
    );
    case(
        "badendian.nrrd",
        header("short", "4 3 2", "endian: middle\nencoding: raw\n\n"),
        &data,
        "endian",
    );
    // Unknown or unsupported types and encodings.
    case(
        "type.nrrd",
        header("quaternion", "4 3 2", ok),
        &data,
        "unknown type",
    );
    case("block.nrrd", header("block", "4 3 2", ok), &data, "block");
    case(
        "bz.nrrd",
        header("short", "4 3 2", "endian: little\nencoding: bzip2\n\n"),
        &data,
        "not supported",
    );
    case(
        "zip.nrrd",
        header("short", "4 3 2", "endian: little\nencoding: zip\n\n"),
        &data,
        "unknown encoding",
    );
    // Dimension mismatches and malformed geometry.
    case(
        "dim.nrrd",
        "NRRD0004\ntype: short\ndimension: 2\nsizes: 4 3 2\nendian: little\nencoding: raw\n\n"
            .into(),
        &data,
        "dimension",
    );
    case(
        "dimword.nrrd",
        "NRRD0004\ntype: short\ndimension: three\nsizes: 4 3 2\nendian: little\nencoding: raw\n\n"
            .into(),
        &data,
        "dimension",
    );
    case(
        "spacings.nrrd",
        header(
            "short",
            "4 3 2",
            "spacings: 1 1\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "spacings",
    );
    case(
        "spacing0.nrrd",
        header(
            "short",
            "4 3 2",
            "spacings: 1 0 1\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "spacing",
    );
    case(
        "dirs.nrrd",
        header(
            "short",
            "4 3 2",
            "space: LPS\nspace directions: (1,0,0) (0,1,0)\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "space directions",
    );
    case(
        "dirs2.nrrd",
        header(
            "short",
            "4 3 2",
            "space: LPS\nspace directions: (1,0,0) (0,1,0) (0,0\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "space directions",
    );
    case("dirs3.nrrd", header("short", "4 3 2", "space: LPS\nspace directions: (1,0,0) (0,1) (0,0,1)\nendian: little\nencoding: raw\n\n"), &data, "components");
    case("dirs4.nrrd", header("short", "4 3 2", "space: LPS\nspace directions: (1,0,0) (0,0,0) (0,0,1)\nendian: little\nencoding: raw\n\n"), &data, "zero");
    case(
        "dirs5.nrrd",
        header(
            "short",
            "4 3 2",
            "space directions: (1,0,0) (0,1,0) (0,0,1)\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "without",
    );
    case("dirs6.nrrd", header("short", "4 3 2", "space: LPS\nspace directions: (1,0,0) (0,1,0) (0,0,x)\nendian: little\nencoding: raw\n\n"), &data, "bad number");
    case(
        "dirs7.nrrd",
        header(
            "short",
            "4 3 2",
            "space: LPS\nspace directions: (1,0,0) (0,1,0) nöné\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "expected",
    );
    case(
        "space.nrrd",
        header(
            "short",
            "4 3 2",
            "space: up-down-sideways\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "unknown space",
    );
    case(
        "origin.nrrd",
        header(
            "short",
            "4 3 2",
            "space: LPS\nspace origin: (1,2)\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "space origin",
    );
    case(
        "kinds.nrrd",
        header(
            "short",
            "4 3 2",
            "kinds: domain domain\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "kinds",
    );
    case(
        "dup.nrrd",
        header(
            "short",
            "4 3 2",
            "endian: little\nendian: big\nencoding: raw\n\n",
        ),
        &data,
        "twice",
    );
    case(
        "skip.nrrd",
        header(
            "short",
            "4 3 2",
            "line skip: -1\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "line skip",
    );
    case(
        "malformed.nrrd",
        header(
            "short",
            "4 3 2",
            "this line has no colon\nendian: little\nencoding: raw\n\n",
        ),
        &data,
        "malformed",
    );
    // Missing data file.
    case(
        "missing.nhdr",
        header(
            "short",
            "4 3 2",
            "endian: little\nencoding: raw\ndata file: nowhere.raw\n",
        ),
        b"",
        "cannot open",
    );
    case(
        "emptydf.nhdr",
        header(
            "short",
            "4 3 2",
            "endian: little\nencoding: raw\ndata file: \n",
        ),
        b"",
        "data file",
    );
    // An attached header with no blank line and no data file.
    case(
        "nodata.nrrd",
        header("short", "4 3 2", "endian: little\nencoding: raw\n"),
        b"",
        "no data",
    );
    // Magic and version.
    case("magic.nrrd", "PNRRD0004\n".into(), &data, "not a NRRD");
    case(
        "version.nrrd",
        "NRRD0009\ntype: short\n".into(),
        &data,
        "version",
    );
    case("empty.nrrd", String::new(), b"", "not a NRRD");
    case(
        "binary.nrrd",
        String::new(),
        &[0xff, 0xfe, 0x00, 0x01, 0x80],
        "not a NRRD",
    );
}

#[test]
fn compressed_data_that_lies_is_refused() {
    let t = TempDir::new("nrrd-gzbad");
    let vals = test_values(ScalarType::F64, 6 * 5 * 4);
    let data = encode(ScalarType::F64, LE, &vals);
    let h = header("double", "6 5 4", "endian: little\nencoding: gzip\n\n");
    let z = gzip(&data);
    // Truncated stream.
    let p = t.write("trunc.nrrd", &cat(&[h.as_bytes(), &z[..z.len() / 2]]));
    expect_format(nrrd::read(&p), &p, "gzip data");
    // Complete stream of too little data.
    let p = t.write(
        "few.nrrd",
        &cat(&[h.as_bytes(), &gzip(&data[..data.len() - 8])]),
    );
    expect_format(nrrd::read(&p), &p, "ends after");
    // Garbage instead of a stream.
    let mut bad = z.clone();
    for b in bad.iter_mut().skip(10).take(40) {
        *b ^= 0x5a;
    }
    let p = t.write("corrupt.nrrd", &cat(&[h.as_bytes(), &bad]));
    expect_format(nrrd::read(&p), &p, "");
    let p = t.write(
        "noise.nrrd",
        &cat(&[h.as_bytes(), b"definitely not deflate data"]),
    );
    expect_format(nrrd::read(&p), &p, "");
    let p = t.write("nothing.nrrd", h.as_bytes());
    expect_format(nrrd::read(&p), &p, "");
    // Extra trailing data after the samples is fine.
    let p = t.write(
        "extra.nrrd",
        &cat(&[h.as_bytes(), &gzip(&cat(&[&data, b"tail"]))]),
    );
    assert_scan(&nrrd::read(&p).unwrap(), [6, 5, 4], &expected(&vals));
}

#[test]
fn oversized_header_is_refused() {
    let t = TempDir::new("nrrd-bighead");
    let mut h = String::from("NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n");
    while h.len() < (1 << 20) + 100 {
        h.push_str("# padding comment line without end\n");
    }
    let p = t.write("big.nrrd", h.as_bytes());
    expect_format(bounded(|| nrrd::read(&p)), &p, "header is longer");
    // One enormous line.
    let p = t.write(
        "line.nrrd",
        &cat(&[b"NRRD0004\n# ", &vec![b'x'; (1 << 20) + 10]]),
    );
    expect_format(nrrd::read(&p), &p, "header is longer");
}

#[test]
fn no_truncation_or_corruption_panics() {
    let t = TempDir::new("nrrd-fuzz");
    let vals = test_values(ScalarType::I16, 24);
    let h = header(
        "short",
        "4 3 2",
        "endian: big\nencoding: raw\nspace: LPS\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nspace origin: (1,2,3)\n\n",
    );
    let full = cat(&[h.as_bytes(), &encode(ScalarType::I16, BE, &vals)]);
    for n in 0..full.len() {
        let p = t.write("cut.nrrd", &full[..n]);
        assert!(nrrd::read(&p).is_err(), "truncated at {n} read fine");
    }
    let hg = header("short", "4 3 2", "endian: big\nencoding: gzip\n\n");
    let fullg = cat(&[hg.as_bytes(), &gzip(&encode(ScalarType::I16, BE, &vals))]);
    for n in 0..fullg.len() {
        let p = t.write("cutg.nrrd", &fullg[..n]);
        assert!(nrrd::read(&p).is_err(), "truncated at {n} read fine");
    }
    // Byte flips anywhere must never panic (they may or may not be errors).
    let mut rng = 0x1234_5678_u64;
    for _ in 0..400 {
        let mut m = full.clone();
        for _ in 0..3 {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let at = (rng >> 33) as usize % h.len();
            m[at] = (rng >> 13) as u8;
        }
        let p = t.write("flip.nrrd", &m);
        let _ = nrrd::read(&p);
    }
}

//! MetaImage reader and writer.

mod common;

use common::*;
use fvr_volume::{metaimage, open, Endian, ScalarType, Space, Volume};

const LE: Endian = Endian::Little;
const BE: Endian = Endian::Big;

const MET: &[(&str, ScalarType)] = &[
    ("MET_UCHAR", ScalarType::U8),
    ("MET_CHAR", ScalarType::I8),
    ("MET_SHORT", ScalarType::I16),
    ("MET_USHORT", ScalarType::U16),
    ("MET_INT", ScalarType::I32),
    ("MET_UINT", ScalarType::U32),
    ("MET_LONG", ScalarType::I32),
    ("MET_ULONG", ScalarType::U32),
    ("MET_LONG_LONG", ScalarType::I64),
    ("MET_ULONG_LONG", ScalarType::U64),
    ("MET_FLOAT", ScalarType::F32),
    ("MET_DOUBLE", ScalarType::F64),
];

fn head(ty: &str, dims: &str, extra: &str, data_file: &str) -> String {
    let nd = dims.split_whitespace().count();
    format!("ObjectType = Image\nNDims = {nd}\nDimSize = {dims}\nElementType = {ty}\n{extra}ElementDataFile = {data_file}\n")
}

#[test]
fn every_type_both_endians_attached() {
    let t = TempDir::new("mha-types");
    for &(name, ty) in MET {
        for (e, key) in [
            (LE, "ElementByteOrderMSB = False\n"),
            (BE, "BinaryDataByteOrderMSB = True\n"),
            (LE, ""),
        ] {
            let vals = test_values(ty, 3 * 2 * 2);
            let h = head(name, "3 2 2", key, "LOCAL");
            let p = t.write("a.mha", &cat(&[h.as_bytes(), &encode(ty, e, &vals)]));
            let scan = metaimage::read(&p).unwrap_or_else(|err| panic!("{name} {e}: {err}"));
            assert_eq!(scan.scalar_type, ty);
            assert_eq!(scan.type_name, name);
            assert_eq!(scan.space, Space::LPS);
            assert_scan(&scan, [3, 2, 2], &expected(&vals));
        }
    }
    // CRLF line endings.
    let vals = test_values(ScalarType::U16, 12);
    let h = head("MET_USHORT", "3 2 2", "", "LOCAL").replace('\n', "\r\n");
    let p = t.write(
        "crlf.mha",
        &cat(&[h.as_bytes(), &encode(ScalarType::U16, LE, &vals)]),
    );
    assert_scan(&metaimage::read(&p).unwrap(), [3, 2, 2], &expected(&vals));
}

#[test]
fn detached_forms_and_header_size() {
    let t = TempDir::new("mhd-detached");
    let ty = ScalarType::I16;
    let vals = test_values(ty, 4 * 3 * 2);
    let data = encode(ty, BE, &vals);
    let msb = "ElementByteOrderMSB = True\n";
    t.write("d.raw", &data);
    let p = t.write("a.mhd", head("MET_SHORT", "4 3 2", msb, "d.raw").as_bytes());
    let scan = open(&p).unwrap();
    assert_scan(&scan, [4, 3, 2], &expected(&vals));
    assert_eq!(scan.files, vec![p.clone(), t.join("d.raw")]);
    // HeaderSize skips bytes; -1 takes the data from the end.
    t.write("h.raw", &cat(&[b"0123456789ab", &data]));
    let p = t.write(
        "b.mhd",
        head(
            "MET_SHORT",
            "4 3 2",
            &format!("{msb}HeaderSize = 12\n"),
            "h.raw",
        )
        .as_bytes(),
    );
    assert_scan(&open(&p).unwrap(), [4, 3, 2], &expected(&vals));
    let p = t.write(
        "c.mhd",
        head(
            "MET_SHORT",
            "4 3 2",
            &format!("{msb}HeaderSize = -1\n"),
            "h.raw",
        )
        .as_bytes(),
    );
    assert_scan(&open(&p).unwrap(), [4, 3, 2], &expected(&vals));
    // LIST, one slice per file, with and without a subdimension.
    t.write("s0.raw", &data[..24]);
    t.write("s1.raw", &data[24..]);
    let p = t.write(
        "d.mhd",
        format!(
            "{}s0.raw\ns1.raw\n",
            head("MET_SHORT", "4 3 2", msb, "LIST")
        )
        .as_bytes(),
    );
    assert_scan(&open(&p).unwrap(), [4, 3, 2], &expected(&vals));
    let p = t.write(
        "e.mhd",
        format!(
            "{}s0.raw\ns1.raw\n",
            head("MET_SHORT", "4 3 2", msb, "LIST 2D")
        )
        .as_bytes(),
    );
    assert_scan(&open(&p).unwrap(), [4, 3, 2], &expected(&vals));
    let p = t.write(
        "f.mhd",
        format!("{}s0.raw\n", head("MET_SHORT", "4 3 2", msb, "LIST 2D")).as_bytes(),
    );
    expect_format(open(&p), &p, "data files");
    // Pattern form.
    t.write("sl_01.raw", &data[..24]);
    t.write("sl_02.raw", &data[24..]);
    let p = t.write(
        "g.mhd",
        head("MET_SHORT", "4 3 2", msb, "sl_%02d.raw 1 2 1").as_bytes(),
    );
    assert_scan(&open(&p).unwrap(), [4, 3, 2], &expected(&vals));
    let p = t.write(
        "h.mhd",
        head("MET_SHORT", "4 3 2", msb, "sl_%02d.raw 1 3 1").as_bytes(),
    );
    expect_format(open(&p), &p, "split");
    // Missing data file.
    let p = t.write(
        "i.mhd",
        head("MET_SHORT", "4 3 2", msb, "nowhere.raw").as_bytes(),
    );
    expect_format(open(&p), &p, "cannot open");
}

#[test]
fn compressed_and_text_data() {
    let t = TempDir::new("mha-zlib");
    let ty = ScalarType::F32;
    let vals = test_values(ty, 5 * 4 * 3);
    let data = encode(ty, LE, &vals);
    let h = head("MET_FLOAT", "5 4 3", "CompressedData = True\n", "LOCAL");
    let p = t.write("z.mha", &cat(&[h.as_bytes(), &zlib(&data)]));
    assert_scan(&open(&p).unwrap(), [5, 4, 3], &expected(&vals));
    let p = t.write("g.mha", &cat(&[h.as_bytes(), &gzip(&data)]));
    assert_scan(&open(&p).unwrap(), [5, 4, 3], &expected(&vals));
    t.write("z.zraw", &zlib(&data));
    let h2 = head(
        "MET_FLOAT",
        "5 4 3",
        "CompressedData = True\nCompressedDataSize = 99\n",
        "z.zraw",
    );
    let p = t.write("z.mhd", h2.as_bytes());
    assert_scan(&open(&p).unwrap(), [5, 4, 3], &expected(&vals));
    // Truncated and corrupt streams.
    let z = zlib(&data);
    let p = t.write("cut.mha", &cat(&[h.as_bytes(), &z[..z.len() / 2]]));
    expect_format(open(&p), &p, "zlib data");
    let p = t.write("cut2.mha", &cat(&[h.as_bytes(), &z[..z.len() - 2]]));
    expect_format(open(&p), &p, "zlib data");
    let p = t.write(
        "junk.mha",
        &cat(&[h.as_bytes(), b"not zlib at all, just text"]),
    );
    expect_format(open(&p), &p, "zlib data");
    // HeaderSize -1 needs raw data.
    let h3 = head(
        "MET_FLOAT",
        "5 4 3",
        "CompressedData = True\nHeaderSize = -1\n",
        "z.zraw",
    );
    let p = t.write("neg.mhd", h3.as_bytes());
    expect_format(open(&p), &t.join("z.zraw"), "byte skip -1");
    // Text data.
    let h = head("MET_SHORT", "3 1 1", "BinaryData = False\n", "LOCAL");
    let p = t.write("txt.mha", format!("{h}1 -2\n300\n").as_bytes());
    assert_scan(&open(&p).unwrap(), [3, 1, 1], &[1.0, -2.0, 300.0]);
}

#[test]
fn geometry_fields() {
    let t = TempDir::new("mha-geom");
    let ty = ScalarType::U8;
    let vals = test_values(ty, 24);
    let data = encode(ty, LE, &vals);
    // The first three values of TransformMatrix are index axis 0's direction (ITK convention).
    let h = head(
        "MET_UCHAR",
        "4 3 2",
        "TransformMatrix = 0 -1 0 1 0 0 0 0 1\nOffset = 1.5 -2 3\nElementSpacing = 0.5 2 3\n\
         AnatomicalOrientation = PLS\nCenterOfRotation = 0 0 0\n",
        "LOCAL",
    );
    let p = t.write("a.mha", &cat(&[h.as_bytes(), &data]));
    let scan = open(&p).unwrap();
    assert_eq!(scan.axis_step(0), [0.0, -0.5, 0.0]);
    assert_eq!(scan.axis_step(1), [2.0, 0.0, 0.0]);
    assert_eq!(scan.axis_step(2), [0.0, 0.0, 3.0]);
    assert_eq!(scan.origin, [1.5, -2.0, 3.0]);
    assert_eq!(scan.volume.spacing(), [0.5, 2.0, 3.0]);
    assert!(scan
        .fields
        .iter()
        .any(|(k, v)| k == "AnatomicalOrientation" && v == "PLS"));
    let map = scan.lps_mapping().unwrap();
    assert_eq!(map.source_axis, [1, 0, 2]);
    assert_eq!(map.flipped, [false, true, false]);
    let lps = scan.to_lps().unwrap();
    assert_eq!(lps.dims(), [3, 4, 2]);
    assert_eq!(lps.spacing(), [2.0, 0.5, 3.0]);
    assert_eq!(lps.get(2, 0, 1), scan.volume.get(3, 2, 1));
    // Aliases: Orientation, Position, ElementSize.
    let h = head(
        "MET_UCHAR",
        "4 3 2",
        "Orientation = 1 0 0 0 1 0 0 0 1\nPosition = 1 2 3\nElementSize = 2 2 2\n",
        "LOCAL",
    );
    let p = t.write("b.mha", &cat(&[h.as_bytes(), &data]));
    let scan = open(&p).unwrap();
    assert_eq!(scan.origin, [1.0, 2.0, 3.0]);
    assert_eq!(scan.volume.spacing(), [2.0, 2.0, 2.0]);
    // 2-D and 4-D.
    let h = head("MET_UCHAR", "6 4", "ElementSpacing = 0.5 0.25\n", "LOCAL");
    let p = t.write("c.mha", &cat(&[h.as_bytes(), &data]));
    let scan = open(&p).unwrap();
    assert_scan(&scan, [6, 4, 1], &expected(&vals));
    assert_eq!(scan.volume.spacing(), [0.5, 0.25, 0.25]);
    let h = head("MET_UCHAR", "4 3 2 1", "", "LOCAL");
    let p = t.write("d.mha", &cat(&[h.as_bytes(), &data]));
    assert_scan(&open(&p).unwrap(), [4, 3, 2], &expected(&vals));
    let h = head("MET_UCHAR", "4 3 1 2", "", "LOCAL");
    let p = t.write("e.mha", &cat(&[h.as_bytes(), &data]));
    expect_format(open(&p), &p, "not spatial");
}

#[test]
fn hostile_headers_are_format_errors() {
    let t = TempDir::new("mha-hostile");
    let ty = ScalarType::I16;
    let data = encode(ty, LE, &test_values(ty, 24));
    let case = |name: &str, h: String, body: &[u8], needle: &str| {
        let p = t.write(name, &cat(&[h.as_bytes(), body]));
        expect_format(bounded(|| open(&p)), &p, needle);
    };
    case(
        "short.mha",
        head("MET_SHORT", "4 3 3", "", "LOCAL"),
        &data,
        "bytes",
    );
    case(
        "huge.mha",
        head("MET_SHORT", "100000 100000 100000", "", "LOCAL"),
        &data,
        "limit",
    );
    case(
        "huge2.mha",
        head("MET_SHORT", "2000 2000 2000", "", "LOCAL"),
        &data,
        "bytes",
    );
    case(
        "huge3.mha",
        head(
            "MET_SHORT",
            "2000 2000 2000",
            "CompressedData = True\n",
            "LOCAL",
        ),
        &zlib(&data),
        "compressed data",
    );
    case(
        "zero.mha",
        head("MET_SHORT", "4 0 2", "", "LOCAL"),
        &data,
        "positive",
    );
    case(
        "neg.mha",
        head("MET_SHORT", "4 -3 2", "", "LOCAL"),
        &data,
        "positive",
    );
    case(
        "count.mha",
        "NDims = 3\nDimSize = 4 3\nElementType = MET_SHORT\nElementDataFile = LOCAL\n".into(),
        &data,
        "DimSize",
    );
    case(
        "nondims.mha",
        "DimSize = 4 3 2\nElementType = MET_SHORT\nElementDataFile = LOCAL\n".into(),
        &data,
        "NDims",
    );
    case(
        "nodims.mha",
        "NDims = 3\nElementType = MET_SHORT\nElementDataFile = LOCAL\n".into(),
        &data,
        "DimSize",
    );
    case(
        "notype.mha",
        "NDims = 3\nDimSize = 4 3 2\nElementDataFile = LOCAL\n".into(),
        &data,
        "ElementType",
    );
    case(
        "nodata.mha",
        "NDims = 3\nDimSize = 4 3 2\nElementType = MET_SHORT\n".into(),
        b"",
        "ElementDataFile",
    );
    case(
        "type.mha",
        head("MET_FOO", "4 3 2", "", "LOCAL"),
        &data,
        "ElementType",
    );
    case(
        "array.mha",
        head("MET_FLOAT_ARRAY", "4 3 2", "", "LOCAL"),
        &data,
        "ElementType",
    );
    case(
        "chan.mha",
        head(
            "MET_SHORT",
            "4 3 2",
            "ElementNumberOfChannels = 3\n",
            "LOCAL",
        ),
        &data,
        "channel",
    );
    case(
        "nd5.mha",
        head("MET_SHORT", "4 3 2 1 1", "", "LOCAL"),
        &data,
        "NDims",
    );
    case(
        "nd1.mha",
        head("MET_SHORT", "24", "", "LOCAL"),
        &data,
        "NDims",
    );
    case(
        "obj.mha",
        head("MET_SHORT", "4 3 2", "", "LOCAL").replace("Image", "Mesh"),
        &data,
        "ObjectType",
    );
    case(
        "bool.mha",
        head(
            "MET_SHORT",
            "4 3 2",
            "ElementByteOrderMSB = maybe\n",
            "LOCAL",
        ),
        &data,
        "True or False",
    );
    case(
        "spacing.mha",
        head("MET_SHORT", "4 3 2", "ElementSpacing = 1 1\n", "LOCAL"),
        &data,
        "ElementSpacing",
    );
    case(
        "spacing0.mha",
        head("MET_SHORT", "4 3 2", "ElementSpacing = 1 0 1\n", "LOCAL"),
        &data,
        "zero",
    );
    case(
        "matrix.mha",
        head("MET_SHORT", "4 3 2", "TransformMatrix = 1 0 0 1\n", "LOCAL"),
        &data,
        "TransformMatrix",
    );
    case(
        "matrix2.mha",
        head(
            "MET_SHORT",
            "4 3 2",
            "TransformMatrix = 1 0 0 0 x 0 0 0 1\n",
            "LOCAL",
        ),
        &data,
        "not a number",
    );
    case(
        "hsize.mhd",
        head("MET_SHORT", "4 3 2", "HeaderSize = -7\n", "d.raw"),
        b"",
        "HeaderSize",
    );
    case(
        "malformed.mha",
        "NDims = 3\nthis is not a field\n".into(),
        &data,
        "malformed",
    );
    case(
        "binary.mha",
        String::new(),
        &[0xff, 0x00, 0x13, 0x37],
        "malformed",
    );
    case("empty.mha", String::new(), b"", "not a MetaImage");
    // Oversized header.
    let mut big = String::from("NDims = 3\n");
    while big.len() < (1 << 20) + 10 {
        big.push_str("Comment = padding padding padding\n");
    }
    case("bighead.mha", big, b"", "longer than");
}

#[test]
fn no_truncation_panics() {
    let t = TempDir::new("mha-fuzz");
    let ty = ScalarType::I16;
    let h = head(
        "MET_SHORT",
        "4 3 2",
        "ElementSpacing = 1 2 3\nOffset = 1 2 3\nTransformMatrix = 1 0 0 0 1 0 0 0 1\n",
        "LOCAL",
    );
    let full = cat(&[h.as_bytes(), &encode(ty, LE, &test_values(ty, 24))]);
    for n in 0..full.len() {
        let p = t.write("cut.mha", &full[..n]);
        assert!(open(&p).is_err(), "truncated at {n} read fine");
    }
    let mut rng = 0x5151_u64;
    for _ in 0..400 {
        let mut m = full.clone();
        for _ in 0..3 {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let at = (rng >> 33) as usize % h.len();
            m[at] = (rng >> 13) as u8;
        }
        let p = t.write("flip.mha", &m);
        let _ = open(&p);
    }
}

#[test]
fn writer_round_trips() {
    let t = TempDir::new("mha-write");
    let vol = Volume::from_fn([3, 5, 2], [0.25, 1.5, 4.0], |i, j, k| {
        (i * 100 + j * 10 + k) as f32 - 0.5
    })
    .unwrap();
    for name in ["w.mha", "w.mhd"] {
        let p = t.join(name);
        metaimage::write(&p, &vol).unwrap();
        let scan = metaimage::read(&p).unwrap();
        assert_eq!(scan.volume, vol);
        // The offset centres the volume on the origin.
        assert_eq!(scan.centre_lps(), [0.0, 0.0, 0.0]);
        assert_eq!(scan.into_lps().unwrap(), vol);
    }
    assert_eq!(t.listing(), vec!["w.mha", "w.mhd", "w.raw"]);
}

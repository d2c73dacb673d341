//! The same volume through every format, the raw reader, dispatch, and the LPS rule.

mod common;

use std::str::FromStr;

use common::*;
use fvr_volume::{
    metaimage, nifti, nrrd, open, open_lps, read_raw, to_lps, write_raw, Endian, ScalarType, Space,
    Volume, VolumeError,
};

fn sample_volume() -> Volume {
    Volume::from_fn([7, 4, 5], [0.5, 1.25, 3.0], |i, j, k| {
        ((i * 7 + j * 13 + k * 29) % 17) as f32 * 0.375 - 2.0 + (i as f32).sqrt()
    })
    .unwrap()
}

#[test]
fn written_formats_read_back_identical() {
    let t = TempDir::new("cross-write");
    let vol = sample_volume();
    nrrd::write(&t.join("v.nrrd"), &vol).unwrap();
    nifti::write(&t.join("v.nii"), &vol).unwrap();
    nifti::write(&t.join("v.nii.gz"), &vol).unwrap();
    metaimage::write(&t.join("v.mha"), &vol).unwrap();
    metaimage::write(&t.join("v.mhd"), &vol).unwrap();
    write_raw(&t.join("v.f32"), &vol).unwrap();
    let raw = read_raw(
        &t.join("v.f32"),
        vol.dims(),
        ScalarType::F32,
        Endian::Little,
        vol.spacing(),
        0,
    )
    .unwrap();
    assert_eq!(raw.volume, vol);
    assert_eq!(raw.to_lps().unwrap(), vol);
    for name in ["v.nrrd", "v.nii", "v.nii.gz", "v.mha", "v.mhd"] {
        let p = t.join(name);
        let scan = open(&p).unwrap();
        assert_eq!(scan.volume, vol, "{name}");
        assert_eq!(open_lps(&p).unwrap(), vol, "{name}");
    }
}

#[test]
fn hand_written_int16_in_every_format_is_identical() {
    let t = TempDir::new("cross-hand");
    let ty = ScalarType::I16;
    let dims = [5usize, 3, 2];
    let vals = test_values(ty, 30);
    let be = encode(ty, Endian::Big, &vals);
    let le = encode(ty, Endian::Little, &vals);
    // NRRD, big-endian gzip, spacings.
    let h = "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 3 2\nspacings: 2 2 4\nendian: big\nencoding: gzip\n\n";
    let a = t.write("a.nrrd", &cat(&[h.as_bytes(), &gzip(&be)]));
    // NIfTI, big-endian, pixdim only.
    let mut hdr = vec![0u8; 352];
    hdr[0..4].copy_from_slice(&348i32.to_be_bytes());
    for (i, d) in [3i16, 5, 3, 2, 1, 1, 1, 1].iter().enumerate() {
        hdr[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_be_bytes());
    }
    hdr[70..72].copy_from_slice(&4i16.to_be_bytes());
    hdr[72..74].copy_from_slice(&16i16.to_be_bytes());
    for (i, p) in [1f32, 2.0, 2.0, 4.0].iter().enumerate() {
        hdr[76 + 4 * i..80 + 4 * i].copy_from_slice(&p.to_be_bytes());
    }
    hdr[108..112].copy_from_slice(&352f32.to_be_bytes());
    hdr[344..348].copy_from_slice(b"n+1\0");
    let b = t.write("b.nii", &cat(&[&hdr, &be]));
    // MetaImage, zlib, little-endian.
    let h = "NDims = 3\nDimSize = 5 3 2\nElementSpacing = 2 2 4\nElementType = MET_SHORT\nCompressedData = True\nElementDataFile = LOCAL\n";
    let c = t.write("c.mha", &cat(&[h.as_bytes(), &zlib(&le)]));
    // Raw with a 7-byte header.
    let d = t.write("d.raw", &cat(&[b"header!", &le]));
    let scans = [
        open(&a).unwrap(),
        open(&b).unwrap(),
        open(&c).unwrap(),
        read_raw(&d, dims, ty, Endian::Little, [2.0, 2.0, 4.0], 7).unwrap(),
    ];
    for s in &scans {
        assert_eq!(s.scalar_type, ty);
        assert_eq!(s.volume, scans[0].volume, "{}", s.reader);
        assert_eq!(s.to_lps().unwrap(), scans[0].volume);
    }
    assert_scan(&scans[0], dims, &expected(&vals));
    // Raw: from the end, and too short.
    let e = read_raw(&d, dims, ty, Endian::Little, [2.0, 2.0, 4.0], -1).unwrap();
    assert_eq!(e.volume, scans[0].volume);
    expect_format(
        read_raw(&d, [5, 3, 3], ty, Endian::Little, [1.0; 3], 0),
        &d,
        "bytes",
    );
    expect_format(
        read_raw(&d, [5, 3, 2], ty, Endian::Little, [1.0; 3], 20),
        &d,
        "bytes",
    );
    expect_format(
        read_raw(
            &d,
            [100000, 100000, 100000],
            ty,
            Endian::Little,
            [1.0; 3],
            0,
        ),
        &d,
        "limit",
    );
    assert!(matches!(
        read_raw(&d, [5, 3, 2], ty, Endian::Little, [1.0, 0.0, 1.0], 0),
        Err(VolumeError::Invalid(_))
    ));
    assert!(matches!(
        read_raw(&d, [5, 0, 2], ty, Endian::Little, [1.0; 3], 0),
        Err(VolumeError::Invalid(_))
    ));
    assert!(matches!(
        read_raw(&d, [5, 3, 2], ty, Endian::Little, [1.0; 3], -2),
        Err(VolumeError::Invalid(_))
    ));
    assert!(matches!(
        read_raw(
            &t.join("missing.raw"),
            [5, 3, 2],
            ty,
            Endian::Little,
            [1.0; 3],
            0
        ),
        Err(VolumeError::Format { .. } | VolumeError::Io { .. })
    ));
}

#[test]
fn scalar_type_and_endian_names() {
    for (s, ty) in [
        ("u8", ScalarType::U8),
        ("uint8", ScalarType::U8),
        ("i8", ScalarType::I8),
        ("int8", ScalarType::I8),
        ("i16", ScalarType::I16),
        ("int16", ScalarType::I16),
        ("short", ScalarType::I16),
        ("u16", ScalarType::U16),
        ("ushort", ScalarType::U16),
        ("i32", ScalarType::I32),
        ("int", ScalarType::I32),
        ("u32", ScalarType::U32),
        ("i64", ScalarType::I64),
        ("u64", ScalarType::U64),
        ("f32", ScalarType::F32),
        ("Float", ScalarType::F32),
        ("f64", ScalarType::F64),
        ("double", ScalarType::F64),
    ] {
        assert_eq!(ScalarType::from_str(s).unwrap(), ty, "{s}");
    }
    for ty in ScalarType::ALL {
        assert_eq!(ty.name().parse::<ScalarType>().unwrap(), ty);
    }
    assert!("u12".parse::<ScalarType>().is_err());
    assert_eq!("little".parse::<Endian>().unwrap(), Endian::Little);
    assert_eq!("BE".parse::<Endian>().unwrap(), Endian::Big);
    assert!("middle".parse::<Endian>().is_err());
}

#[test]
fn open_dispatches_on_extension_and_magic() {
    let t = TempDir::new("cross-open");
    let vol = sample_volume();
    nrrd::write(&t.join("a.nrrd"), &vol).unwrap();
    nifti::write(&t.join("b.nii"), &vol).unwrap();
    nifti::write(&t.join("c.nii.gz"), &vol).unwrap();
    metaimage::write(&t.join("d.mha"), &vol).unwrap();
    for (from, to, reader) in [
        ("a.nrrd", "a.dat", "nrrd"),
        ("b.nii", "b.dat", "nifti"),
        ("c.nii.gz", "c.dat", "nifti"),
        ("d.mha", "d.dat", "metaimage"),
    ] {
        assert_eq!(open(&t.join(from)).unwrap().reader, reader);
        std::fs::copy(t.join(from), t.join(to)).unwrap();
        let s = open(&t.join(to)).unwrap();
        assert_eq!(s.reader, reader);
        assert_eq!(s.volume, vol);
    }
    let p = t.write("e.dat", b"just some text\n");
    expect_format(open(&p), &p, "unrecognised");
    assert!(matches!(
        open(&t.join("nothing.nrrd")),
        Err(VolumeError::Io { .. })
    ));
}

/// For each of the 48 axis-aligned orientations, in an LPS and a RAS file: after `to_lps` the
/// sample at output voxel (a, b, c) is the one whose LPS position is `corner + (a·sx, b·sy, c·sz)`
/// with x toward Left, y toward Posterior, z toward Superior.
#[test]
fn to_lps_rule_for_all_signed_permutations() {
    let t = TempDir::new("cross-lps");
    let dims = [4usize, 3, 2];
    let steps = [2.0f64, 3.0, 5.0];
    let perms = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    // A value that identifies an LPS position.
    let f = |w: [f64; 3]| (w[0] + 1000.0 * w[1] + 1_000_000.0 * w[2]) as f32;
    let mut n = 0;
    for space in [Space::LPS, Space::RAS] {
        let to_lps_sign = if space == Space::RAS {
            [-1.0, -1.0, 1.0]
        } else {
            [1.0; 3]
        };
        for perm in perms {
            for signs in 0..8 {
                // Column c of the file's matrix: along world axis perm[c], sign from bit c.
                let cols: Vec<[f64; 3]> = (0..3)
                    .map(|c| {
                        let mut v = [0.0; 3];
                        v[perm[c]] = if signs >> c & 1 == 1 {
                            -steps[c]
                        } else {
                            steps[c]
                        };
                        v
                    })
                    .collect();
                let origin = [10.0, -20.0, 30.0];
                let lps_of = |i: usize, j: usize, k: usize| -> [f64; 3] {
                    let idx = [i as f64, j as f64, k as f64];
                    std::array::from_fn(|r| {
                        let w = origin[r] + (0..3).map(|c| cols[c][r] * idx[c]).sum::<f64>();
                        w * to_lps_sign[r]
                    })
                };
                let mut vals = Vec::new();
                for k in 0..dims[2] {
                    for j in 0..dims[1] {
                        for i in 0..dims[0] {
                            vals.push(f(lps_of(i, j, k)) as f64);
                        }
                    }
                }
                let dirs: Vec<String> = cols
                    .iter()
                    .map(|c| format!("({},{},{})", c[0], c[1], c[2]))
                    .collect();
                let h = format!(
                    "NRRD0004\ntype: double\ndimension: 3\nsizes: 4 3 2\nspace: {}\n\
                     space directions: {}\nspace origin: (10,-20,30)\nendian: little\n\
                     encoding: raw\n\n",
                    if space == Space::RAS { "RAS" } else { "LPS" },
                    dirs.join(" ")
                );
                let p = t.write(
                    &format!("o{n}.nrrd"),
                    &cat(&[
                        h.as_bytes(),
                        &encode(ScalarType::F64, Endian::Little, &vals),
                    ]),
                );
                n += 1;
                let scan = open(&p).unwrap();
                let lps = to_lps(&scan).unwrap();
                let sp = lps.spacing();
                let od = lps.dims();
                // The LPS corner: the smallest LPS coordinate along each axis.
                let mut corner = [f64::INFINITY; 3];
                for &(i, j, k) in &[(0, 0, 0), (3, 2, 1)] {
                    let w = lps_of(i, j, k);
                    for r in 0..3 {
                        corner[r] = corner[r].min(w[r]);
                    }
                }
                for c in 0..od[2] {
                    for b in 0..od[1] {
                        for a in 0..od[0] {
                            let w = [
                                corner[0] + a as f64 * sp[0],
                                corner[1] + b as f64 * sp[1],
                                corner[2] + c as f64 * sp[2],
                            ];
                            assert_eq!(
                                lps.get(a, b, c),
                                f(w),
                                "{space} perm {perm:?} signs {signs}"
                            );
                        }
                    }
                }
                // Each output axis's spacing is the step of the file axis that became it.
                let map = scan.lps_mapping().unwrap();
                for r in 0..3 {
                    assert_eq!(sp[r], steps[map.source_axis[r]]);
                    assert_eq!(od[r], dims[map.source_axis[r]]);
                }
                // The centre in LPS is the mean of the corners.
                let centre = scan.centre_lps();
                for r in 0..3 {
                    let expect = corner[r] + (od[r] as f64 - 1.0) * sp[r] / 2.0;
                    assert!((centre[r] - expect).abs() < 1e-9);
                }
                // into_lps agrees.
                assert_eq!(scan.into_lps().unwrap(), lps);
            }
        }
    }
    assert_eq!(n, 96);
}

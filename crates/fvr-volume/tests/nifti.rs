//! NIfTI-1 reader and writer.

mod common;

use common::*;
use fvr_volume::{nifti, open, Endian, ScalarType, Space, Volume};

const LE: Endian = Endian::Little;
const BE: Endian = Endian::Big;

/// A hand-built NIfTI-1 header.
#[derive(Clone)]
struct Hdr {
    dim: [i16; 8],
    datatype: i16,
    bitpix: i16,
    pixdim: [f32; 8],
    vox_offset: f32,
    slope: f32,
    inter: f32,
    xyzt_units: u8,
    qform_code: i16,
    sform_code: i16,
    quat: [f32; 6],
    srow: [[f32; 4]; 3],
    magic: [u8; 4],
}

impl Hdr {
    fn new(dims: [i16; 3], ty: ScalarType) -> Hdr {
        let (datatype, bitpix) = code(ty);
        Hdr {
            dim: [3, dims[0], dims[1], dims[2], 1, 1, 1, 1],
            datatype,
            bitpix,
            pixdim: [1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            vox_offset: 352.0,
            slope: 0.0,
            inter: 0.0,
            xyzt_units: 2,
            qform_code: 0,
            sform_code: 0,
            quat: [0.0; 6],
            srow: [[0.0; 4]; 3],
            magic: *b"n+1\0",
        }
    }

    fn bytes(&self, e: Endian) -> Vec<u8> {
        let mut h = vec![0u8; 348];
        let put = |h: &mut Vec<u8>, at: usize, b: Vec<u8>| h[at..at + b.len()].copy_from_slice(&b);
        let i16b = |v: i16| {
            if e == LE {
                v.to_le_bytes().to_vec()
            } else {
                v.to_be_bytes().to_vec()
            }
        };
        let f32b = |v: f32| {
            if e == LE {
                v.to_le_bytes().to_vec()
            } else {
                v.to_be_bytes().to_vec()
            }
        };
        put(
            &mut h,
            0,
            if e == LE {
                348i32.to_le_bytes().to_vec()
            } else {
                348i32.to_be_bytes().to_vec()
            },
        );
        for i in 0..8 {
            put(&mut h, 40 + 2 * i, i16b(self.dim[i]));
            put(&mut h, 76 + 4 * i, f32b(self.pixdim[i]));
        }
        put(&mut h, 70, i16b(self.datatype));
        put(&mut h, 72, i16b(self.bitpix));
        put(&mut h, 108, f32b(self.vox_offset));
        put(&mut h, 112, f32b(self.slope));
        put(&mut h, 116, f32b(self.inter));
        h[123] = self.xyzt_units;
        put(&mut h, 252, i16b(self.qform_code));
        put(&mut h, 254, i16b(self.sform_code));
        for i in 0..6 {
            put(&mut h, 256 + 4 * i, f32b(self.quat[i]));
        }
        for r in 0..3 {
            for c in 0..4 {
                put(&mut h, 280 + 16 * r + 4 * c, f32b(self.srow[r][c]));
            }
        }
        put(&mut h, 344, self.magic.to_vec());
        h
    }

    /// Header, padding up to vox_offset, data.
    fn file(&self, e: Endian, data: &[u8]) -> Vec<u8> {
        let mut f = self.bytes(e);
        f.resize(self.vox_offset as usize, 0);
        f.extend_from_slice(data);
        f
    }
}

fn code(ty: ScalarType) -> (i16, i16) {
    match ty {
        ScalarType::U8 => (2, 8),
        ScalarType::I16 => (4, 16),
        ScalarType::I32 => (8, 32),
        ScalarType::F32 => (16, 32),
        ScalarType::F64 => (64, 64),
        ScalarType::I8 => (256, 8),
        ScalarType::U16 => (512, 16),
        ScalarType::U32 => (768, 32),
        ScalarType::I64 => (1024, 64),
        ScalarType::U64 => (1280, 64),
    }
}

#[test]
fn every_datatype_both_endians_plain_and_gzip() {
    let t = TempDir::new("nii-types");
    for ty in ScalarType::ALL {
        for e in [LE, BE] {
            let vals = test_values(ty, 3 * 4 * 2);
            let h = Hdr::new([3, 4, 2], ty);
            let file = h.file(e, &encode(ty, e, &vals));
            let p = t.write("a.nii", &file);
            let scan = nifti::read(&p).unwrap_or_else(|err| panic!("{ty} {e}: {err}"));
            assert_eq!(scan.scalar_type, ty);
            assert_scan(&scan, [3, 4, 2], &expected(&vals));
            assert_eq!(scan.space, Space::Unknown);
            let p = t.write("a.nii.gz", &gzip(&file));
            let scan = open(&p).unwrap();
            assert_eq!(scan.reader, "nifti");
            assert_scan(&scan, [3, 4, 2], &expected(&vals));
        }
    }
}

#[test]
fn hdr_img_pair() {
    let t = TempDir::new("nii-pair");
    let ty = ScalarType::I16;
    let vals = test_values(ty, 2 * 3 * 4);
    let mut h = Hdr::new([2, 3, 4], ty);
    h.magic = *b"ni1\0";
    h.vox_offset = 0.0;
    t.write("p.hdr", &h.bytes(BE));
    t.write("p.img", &encode(ty, BE, &vals));
    for name in ["p.hdr", "p.img"] {
        let scan = open(&t.join(name)).unwrap();
        assert_scan(&scan, [2, 3, 4], &expected(&vals));
        assert_eq!(scan.files, vec![t.join("p.hdr"), t.join("p.img")]);
    }
    // Compressed image with an offset.
    h.vox_offset = 16.0;
    t.write("q.hdr", &h.bytes(LE));
    t.write(
        "q.img.gz",
        &gzip(&cat(&[&[7u8; 16], &encode(ty, LE, &vals)])),
    );
    assert_scan(
        &open(&t.join("q.hdr")).unwrap(),
        [2, 3, 4],
        &expected(&vals),
    );
    // Missing image file.
    t.write("r.hdr", &h.bytes(LE));
    expect_format(open(&t.join("r.hdr")), &t.join("r.img"), "cannot open");
    // A single-file header opened as a pair, and a pair header named .nii.
    let mut single = h.clone();
    single.magic = *b"n+1\0";
    t.write("s.hdr", &single.bytes(LE));
    expect_format(open(&t.join("s.hdr")), &t.join("s.hdr"), "n+1");
    let p = t.write("u.nii", &h.bytes(LE));
    expect_format(open(&p), &p, "ni1");
}

#[test]
fn scaling_and_offsets() {
    let t = TempDir::new("nii-scale");
    let ty = ScalarType::I16;
    let vals = test_values(ty, 8);
    let data = encode(ty, LE, &vals);
    let mut h = Hdr::new([2, 2, 2], ty);
    h.slope = 2.0;
    h.inter = -10.0;
    let p = t.write("a.nii", &h.file(LE, &data));
    let want: Vec<f32> = vals.iter().map(|v| (v * 2.0 - 10.0) as f32).collect();
    assert_scan(&nifti::read(&p).unwrap(), [2, 2, 2], &want);
    for slope in [0.0, f32::NAN, f32::INFINITY] {
        h.slope = slope;
        let p = t.write("b.nii", &h.file(LE, &data));
        assert_scan(&nifti::read(&p).unwrap(), [2, 2, 2], &expected(&vals));
    }
    // vox_offset past an extension block.
    let mut h = Hdr::new([2, 2, 2], ty);
    h.vox_offset = 480.0;
    let p = t.write("c.nii", &h.file(LE, &data));
    assert_scan(&nifti::read(&p).unwrap(), [2, 2, 2], &expected(&vals));
    let p = t.write("c.nii.gz", &gzip(&h.file(LE, &data)));
    assert_scan(&nifti::read(&p).unwrap(), [2, 2, 2], &expected(&vals));
}

fn assert_mat(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) {
    for r in 0..3 {
        for c in 0..3 {
            assert!((a[r][c] - b[r][c]).abs() < 1e-6, "{a:?} != {b:?}");
        }
    }
}

#[test]
fn qform_sform_and_pixdim() {
    let t = TempDir::new("nii-orient");
    let ty = ScalarType::U8;
    let vals = test_values(ty, 2 * 3 * 4);
    let data = encode(ty, LE, &vals);
    // qform: 90° about z, pixdim (1, 2, 3), qfac −1.
    let mut h = Hdr::new([2, 3, 4], ty);
    h.qform_code = 1;
    let s = std::f32::consts::FRAC_1_SQRT_2;
    h.quat = [0.0, 0.0, s, 5.0, -6.0, 7.0];
    h.pixdim = [-1.0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0];
    let p = t.write("q.nii", &h.file(LE, &data));
    let scan = nifti::read(&p).unwrap();
    assert_eq!(scan.space, Space::RAS);
    assert_mat(
        scan.index_to_world,
        [[0.0, -2.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -3.0]],
    );
    assert_eq!(scan.origin, [5.0, -6.0, 7.0]);
    let sp = scan.volume.spacing();
    assert!((sp[0] - 1.0).abs() < 1e-6 && (sp[1] - 2.0).abs() < 1e-6 && (sp[2] - 3.0).abs() < 1e-6);
    // RAS col0 = +A → LPS −y; col1 = −R = L → LPS +x; col2 = I → LPS −z.
    let map = scan.lps_mapping().unwrap();
    assert_eq!(map.source_axis, [1, 0, 2]);
    assert_eq!(map.flipped, [false, true, true]);
    let lps = scan.to_lps().unwrap();
    assert_eq!(lps.dims(), [3, 2, 4]);
    assert_eq!(lps.get(0, 0, 0), scan.volume.get(1, 0, 3));
    assert_eq!(lps.get(2, 1, 1), scan.volume.get(0, 2, 2));
    // The sform wins when both are set.
    h.sform_code = 2;
    h.srow = [
        [-0.5, 0.0, 0.0, 1.0],
        [0.0, 0.25, 0.0, 2.0],
        [0.0, 0.0, 4.0, 3.0],
    ];
    let p = t.write("s.nii", &h.file(LE, &data));
    let scan = nifti::read(&p).unwrap();
    assert_mat(
        scan.index_to_world,
        [[-0.5, 0.0, 0.0], [0.0, 0.25, 0.0], [0.0, 0.0, 4.0]],
    );
    assert_eq!(scan.origin, [1.0, 2.0, 3.0]);
    assert_eq!(scan.volume.spacing(), [0.5, 0.25, 4.0]);
    assert_eq!(scan.lps_mapping().unwrap().flipped, [false, true, false]);
    // Metres are converted to millimetres.
    h.xyzt_units = 1;
    let p = t.write("m.nii", &h.file(LE, &data));
    assert_eq!(
        nifti::read(&p).unwrap().volume.spacing(),
        [500.0, 250.0, 4000.0]
    );
    // Neither: pixdim only, no frame.
    let mut h = Hdr::new([2, 3, 4], ty);
    h.pixdim = [1.0, 0.5, 0.75, 2.5, 0.0, 0.0, 0.0, 0.0];
    let p = t.write("p.nii", &h.file(LE, &data));
    let scan = nifti::read(&p).unwrap();
    assert_eq!(scan.space, Space::Unknown);
    assert_eq!(scan.volume.spacing(), [0.5, 0.75, 2.5]);
    assert_eq!(scan.to_lps().unwrap(), scan.volume);
    // Bad pixdim.
    h.pixdim[2] = 0.0;
    let p = t.write("bad.nii", &h.file(LE, &data));
    expect_format(nifti::read(&p), &p, "pixdim[2]");
}

#[test]
fn oblique_volumes_are_refused_by_to_lps() {
    let t = TempDir::new("nii-oblique");
    let ty = ScalarType::U8;
    let data = encode(ty, LE, &test_values(ty, 8));
    let rot = |a: f32| {
        let (s, c) = a.sin_cos();
        [[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
    };
    let mut h = Hdr::new([2, 2, 2], ty);
    h.sform_code = 1;
    h.srow = rot(10f32.to_radians());
    let p = t.write("obl.nii", &h.file(LE, &data));
    let scan = nifti::read(&p).unwrap();
    expect_format(scan.to_lps(), &p, "oblique");
    // open_lps resamples oblique scans onto an LPS grid instead (see the crate docs).
    assert!(scan.is_oblique());
    let vol = fvr_volume::open_lps(&p).unwrap();
    assert!(vol.spacing().iter().all(|s| (s - 1.0).abs() < 1e-6)); // f32 srow
    assert_eq!(vol, scan.to_lps_resampled().unwrap());
    // Below the tolerance: accepted as axis-aligned.
    h.srow = rot(5e-4);
    let p = t.write("near.nii", &h.file(LE, &data));
    let scan = nifti::read(&p).unwrap();
    let map = scan.lps_mapping().unwrap();
    assert!(map.obliquity > 0.0 && map.obliquity < 1e-3);
    assert_eq!(map.flipped, [true, true, false]);
    // Degenerate: two axes along the same direction.
    h.srow = [
        [1.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    let p = t.write("degen.nii", &h.file(LE, &data));
    expect_format(nifti::read(&p).unwrap().to_lps(), &p, "degenerate");
}

#[test]
fn two_and_four_dimensional() {
    let t = TempDir::new("nii-dims");
    let ty = ScalarType::F32;
    let vals = test_values(ty, 12);
    let data = encode(ty, LE, &vals);
    let mut h = Hdr::new([4, 3, 0], ty);
    h.dim[0] = 2;
    let p = t.write("a.nii", &h.file(LE, &data));
    assert_scan(&nifti::read(&p).unwrap(), [4, 3, 1], &expected(&vals));
    let mut h = Hdr::new([2, 3, 2], ty);
    h.dim[0] = 4;
    h.dim[4] = 1;
    let p = t.write("b.nii", &h.file(LE, &data));
    assert_scan(&nifti::read(&p).unwrap(), [2, 3, 2], &expected(&vals));
    h.dim = [4, 2, 3, 1, 2, 1, 1, 1];
    let p = t.write("c.nii", &h.file(LE, &data));
    expect_format(nifti::read(&p), &p, "not spatial");
}

#[test]
fn hostile_headers_are_format_errors() {
    let t = TempDir::new("nii-hostile");
    let ty = ScalarType::I16;
    let vals = test_values(ty, 24);
    let data = encode(ty, LE, &vals);
    let good = Hdr::new([2, 3, 4], ty);
    let case = |name: &str, bytes: Vec<u8>, needle: &str| {
        let p = t.write(name, &bytes);
        expect_format(bounded(|| open(&p)), &p, needle);
    };
    let with = |f: &dyn Fn(&mut Hdr)| {
        let mut h = good.clone();
        f(&mut h);
        h
    };
    case("short.nii", good.file(LE, &data[..40]), "bytes");
    case("tiny.nii", good.bytes(LE)[..100].to_vec(), "too short");
    case("empty.nii", Vec::new(), "too short");
    let mut b = good.file(LE, &data);
    b[0..4].copy_from_slice(&1234i32.to_le_bytes());
    case("size.nii", b.clone(), "not a NIfTI-1");
    b[0..4].copy_from_slice(&540i32.to_le_bytes());
    case("two.nii", b, "NIfTI-2");
    case(
        "magic.nii",
        with(&|h| h.magic = *b"abc\0").file(LE, &data),
        "magic",
    );
    case(
        "complex.nii",
        with(&|h| h.datatype = 32).file(LE, &data),
        "complex",
    );
    case(
        "rgb.nii",
        with(&|h| h.datatype = 128).file(LE, &data),
        "RGB",
    );
    case(
        "dtype.nii",
        with(&|h| h.datatype = 999).file(LE, &data),
        "datatype",
    );
    case(
        "dimneg.nii",
        with(&|h| h.dim[2] = -3).file(LE, &data),
        "positive",
    );
    case(
        "dimzero.nii",
        with(&|h| h.dim[3] = 0).file(LE, &data),
        "positive",
    );
    case(
        "dim0.nii",
        with(&|h| h.dim[0] = 0).file(LE, &data),
        "dim[0]",
    );
    case(
        "dim8.nii",
        with(&|h| h.dim[0] = 8).file(LE, &data),
        "dim[0]",
    );
    case("dim1.nii", with(&|h| h.dim[0] = 1).file(LE, &data), "1-D");
    let mut b = with(&|h| h.vox_offset = 100.0).bytes(LE);
    b.extend_from_slice(&data);
    case("offset.nii", b, "vox_offset");
    case(
        "offsetnan.nii",
        {
            let mut b = with(&|h| h.vox_offset = f32::NAN).bytes(LE);
            b.extend_from_slice(&data);
            b
        },
        "vox_offset",
    );
    case(
        "offsetbig.nii",
        {
            let mut b = with(&|h| h.vox_offset = 1.0e9).bytes(LE);
            b.extend_from_slice(&data);
            b
        },
        "bytes",
    );
    // Huge claims fail fast.
    let huge = with(&|h| h.dim = [3, 32767, 32767, 32767, 1, 1, 1, 1]);
    case("huge.nii", huge.file(LE, &data), "limit");
    let big = with(&|h| h.dim = [3, 2000, 2000, 2000, 1, 1, 1, 1]);
    case("big.nii", big.file(LE, &data), "bytes");
    case("big.nii.gz", gzip(&big.file(LE, &data)), "compressed data");
    // gzip damage.
    let z = gzip(&good.file(BE, &data));
    case("trunc.nii.gz", z[..z.len() - 30].to_vec(), "gzip");
    case("trunc2.nii.gz", z[..z.len() - 4].to_vec(), "gzip");
    case("hdrcut.nii.gz", z[..20].to_vec(), "");
}

#[test]
fn no_truncation_panics() {
    let t = TempDir::new("nii-fuzz");
    let ty = ScalarType::I16;
    let mut h = Hdr::new([2, 3, 4], ty);
    h.qform_code = 1;
    h.quat = [0.3, 0.4, 0.5, 1.0, 2.0, 3.0];
    let full = h.file(BE, &encode(ty, BE, &test_values(ty, 24)));
    for n in 0..full.len() {
        let p = t.write("cut.nii", &full[..n]);
        assert!(nifti::read(&p).is_err(), "truncated at {n} read fine");
    }
    let mut rng = 0x9e37_79b9_u64;
    for _ in 0..500 {
        let mut m = full.clone();
        for _ in 0..4 {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let at = (rng >> 33) as usize % 348;
            m[at] = (rng >> 13) as u8;
        }
        let p = t.write("flip.nii", &m);
        if let Ok(s) = nifti::read(&p) {
            let _ = s.to_lps();
        }
    }
}

#[test]
fn writer_round_trips() {
    let t = TempDir::new("nii-write");
    let vol = Volume::from_fn([7, 4, 3], [0.5, 0.75, 2.0], |i, j, k| {
        i as f32 - 2.5 * j as f32 + 100.0 * k as f32
    })
    .unwrap();
    for name in ["w.nii", "w.nii.gz"] {
        let p = t.join(name);
        nifti::write(&p, &vol).unwrap();
        let scan = nifti::read(&p).unwrap();
        assert_eq!(scan.volume, vol);
        assert_eq!(scan.scalar_type, ScalarType::F32);
    }
    assert_eq!(t.listing(), vec!["w.nii", "w.nii.gz"]);
    let too_big = Volume::new([40000, 1, 1], [1.0; 3], vec![0.0; 40000]).unwrap();
    assert!(nifti::write(&t.join("x.nii"), &too_big).is_err());
    assert_eq!(t.listing(), vec!["w.nii", "w.nii.gz"]);
}

//! DICOM series: hand-built files (explicit and implicit VR little endian) for sorting,
//! spacing, rescale, warnings, oblique resampling, series selection and hostile input.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use fvr_volume::{dicom, open, open_lps, OpenOptions, ScalarType, Space, VolumeError};

/// One element, explicit VR little endian; values padded to even length.
fn el(group: u16, elem: u16, vr: &[u8; 2], value: &[u8]) -> Vec<u8> {
    let mut v = value.to_vec();
    if v.len() % 2 == 1 {
        v.push(if vr == b"UI" || vr == b"OB" || vr == b"OW" {
            0
        } else {
            b' '
        });
    }
    let mut out = Vec::new();
    out.extend_from_slice(&group.to_le_bytes());
    out.extend_from_slice(&elem.to_le_bytes());
    out.extend_from_slice(vr);
    let long = matches!(vr, b"OB" | b"OW" | b"SQ" | b"UN" | b"UT" | b"OF");
    if long {
        out.extend_from_slice(&[0, 0]);
        out.extend_from_slice(&(v.len() as u32).to_le_bytes());
    } else {
        out.extend_from_slice(&(v.len() as u16).to_le_bytes());
    }
    out.extend_from_slice(&v);
    out
}

/// One element, implicit VR little endian.
fn el_implicit(group: u16, elem: u16, value: &[u8]) -> Vec<u8> {
    let mut v = value.to_vec();
    if v.len() % 2 == 1 {
        v.push(b' ');
    }
    let mut out = Vec::new();
    out.extend_from_slice(&group.to_le_bytes());
    out.extend_from_slice(&elem.to_le_bytes());
    out.extend_from_slice(&(v.len() as u32).to_le_bytes());
    out.extend_from_slice(&v);
    out
}

fn us(v: u16) -> Vec<u8> {
    v.to_le_bytes().to_vec()
}

/// A slice description for [`dicom_file`].
#[derive(Clone)]
struct Img {
    series: String,
    rows: u16,
    cols: u16,
    ipp: [f64; 3],
    iop: [f64; 6],
    spacing: [f64; 2],
    thickness: Option<f64>,
    slope: Option<(f64, f64)>,
    signed: bool,
    pixels: Vec<i32>,
    implicit: bool,
}

impl Img {
    fn new(series: &str, rows: u16, cols: u16, z: f64, pixels: Vec<i32>) -> Img {
        Img {
            series: series.into(),
            rows,
            cols,
            ipp: [-10.0, -20.0, z],
            iop: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            spacing: [0.5, 0.25],
            thickness: None,
            slope: None,
            signed: true,
            pixels,
            implicit: false,
        }
    }
}

fn ds(v: &[f64]) -> Vec<u8> {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join("\\")
        .into_bytes()
}

fn dicom_file(img: &Img) -> Vec<u8> {
    let ts: &[u8] = if img.implicit {
        b"1.2.840.10008.1.2"
    } else {
        b"1.2.840.10008.1.2.1"
    };
    let mut meta = Vec::new();
    meta.extend(el(0x0002, 0x0001, b"OB", &[0, 1]));
    meta.extend(el(0x0002, 0x0002, b"UI", b"1.2.840.10008.5.1.4.1.1.2"));
    meta.extend(el(0x0002, 0x0003, b"UI", b"1.2.3.4.5.6"));
    meta.extend(el(0x0002, 0x0010, b"UI", ts));
    meta.extend(el(0x0002, 0x0012, b"UI", b"1.2.3.4"));
    let mut out = vec![0u8; 128];
    out.extend_from_slice(b"DICM");
    out.extend(el(
        0x0002,
        0x0000,
        b"UL",
        &(meta.len() as u32).to_le_bytes(),
    ));
    out.extend(meta);
    let px: Vec<u8> = img
        .pixels
        .iter()
        .flat_map(|&v| (v as i16).to_le_bytes())
        .collect();
    let mut items: Vec<(u16, u16, [u8; 2], Vec<u8>)> = vec![
        (0x0008, 0x0060, *b"CS", b"CT".to_vec()),
        (0x0008, 0x103E, *b"LO", b"test series".to_vec()),
        (0x0020, 0x000E, *b"UI", img.series.as_bytes().to_vec()),
        (0x0020, 0x0032, *b"DS", ds(&img.ipp)),
        (0x0020, 0x0037, *b"DS", ds(&img.iop)),
        (0x0028, 0x0002, *b"US", us(1)),
        (0x0028, 0x0004, *b"CS", b"MONOCHROME2".to_vec()),
        (0x0028, 0x0010, *b"US", us(img.rows)),
        (0x0028, 0x0011, *b"US", us(img.cols)),
        (0x0028, 0x0030, *b"DS", ds(&img.spacing)),
        (0x0028, 0x0100, *b"US", us(16)),
        (0x0028, 0x0101, *b"US", us(16)),
        (0x0028, 0x0102, *b"US", us(15)),
        (0x0028, 0x0103, *b"US", us(img.signed as u16)),
    ];
    if let Some(t) = img.thickness {
        items.push((0x0018, 0x0050, *b"DS", ds(&[t])));
    }
    if let Some((m, b)) = img.slope {
        items.push((0x0028, 0x1052, *b"DS", ds(&[b])));
        items.push((0x0028, 0x1053, *b"DS", ds(&[m])));
    }
    items.sort_by_key(|i| (i.0, i.1));
    items.push((0x7FE0, 0x0010, *b"OW", px));
    for (g, e, vr, v) in items {
        if img.implicit {
            out.extend(el_implicit(g, e, &v));
        } else {
            out.extend(el(g, e, &vr, &v));
        }
    }
    out
}

fn pixels(rows: usize, cols: usize, k: i32) -> Vec<i32> {
    (0..rows * cols)
        .map(|i| (i as i32 * 7 + k * 100) % 1000 - 300)
        .collect()
}

fn write_series(t: &TempDir, imgs: &[(&str, Img)]) -> Vec<PathBuf> {
    imgs.iter()
        .map(|(name, img)| t.write(name, &dicom_file(img)))
        .collect()
}

#[test]
fn sorts_by_position_and_applies_rescale() {
    let t = TempDir::new("dcm-sort");
    let (r, c) = (3usize, 4usize);
    let mut imgs = Vec::new();
    // File names in the reverse order of the positions; z = 5, 7, 9, 11.
    for (k, name) in ["d", "c", "b", "a"].iter().enumerate() {
        let mut img = Img::new(
            "1.2.3",
            r as u16,
            c as u16,
            5.0 + 2.0 * k as f64,
            pixels(r, c, k as i32),
        );
        img.slope = Some((2.0, -1024.0));
        img.thickness = Some(2.0);
        imgs.push((*name, img));
    }
    // A file that is not DICOM is skipped (with a warning).
    t.write("notes.txt", b"hello");
    write_series(&t, &imgs);
    let scan = open(t.path()).unwrap();
    // Described slice by slice (`fvr info`): the same facts as the full read.
    let d = fvr_volume::describe(t.path(), &Default::default()).unwrap();
    assert_eq!(
        d.volume.stats,
        fvr_core::SampleStats::of(scan.volume.data())
    );
    assert_eq!(d.warnings, scan.warnings);
    assert_eq!(
        (d.index_to_world, d.origin),
        (scan.index_to_world, scan.origin)
    );
    assert_eq!(scan.reader, "dicom");
    assert_eq!(scan.scalar_type, ScalarType::I16);
    assert_eq!(scan.space, Space::LPS);
    assert_eq!(scan.volume.dims(), [c, r, 4]);
    assert_eq!(scan.volume.spacing(), [0.25, 0.5, 2.0]);
    // PixelSpacing = (row spacing 0.5, column spacing 0.25): x steps 0.25, y steps 0.5.
    assert_eq!(scan.index_to_world[0][0], 0.25);
    assert_eq!(scan.index_to_world[1][1], 0.5);
    assert_eq!(scan.origin, [-10.0, -20.0, 5.0]);
    let names: Vec<String> = scan
        .files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["d", "c", "b", "a"]);
    for k in 0..4 {
        let px = pixels(r, c, k as i32);
        for j in 0..r {
            for i in 0..c {
                let want = px[j * c + i] as f32 * 2.0 - 1024.0;
                assert_eq!(scan.volume.get(i, j, k), want);
            }
        }
    }
    assert!(
        scan.warnings.iter().any(|w| w.contains("not DICOM")),
        "{:?}",
        scan.warnings
    );
    assert!(!scan.warnings.iter().any(|w| w.contains("gap")));
    // Axis-aligned: open_lps keeps the order.
    assert_eq!(open_lps(t.path()).unwrap(), scan.volume);
    // The same files given as a list, and implicit VR, read the same.
    let files: Vec<PathBuf> = ["a", "b", "c", "d"].iter().map(|n| t.join(n)).collect();
    let listed = dicom::read_files(&files, None).unwrap();
    assert_eq!(listed.volume, scan.volume);
    let t2 = TempDir::new("dcm-implicit");
    let imp: Vec<(&str, Img)> = imgs
        .iter()
        .map(|(n, i)| {
            let mut i = i.clone();
            i.implicit = true;
            (*n, i)
        })
        .collect();
    write_series(&t2, &imp);
    assert_eq!(open(t2.path()).unwrap().volume, scan.volume);
}

#[test]
fn gaps_uneven_spacing_and_thickness_are_warned() {
    let t = TempDir::new("dcm-gap");
    let zs = [0.0, 2.0, 4.0, 10.0, 12.0];
    let imgs: Vec<(String, Img)> = zs
        .iter()
        .enumerate()
        .map(|(k, &z)| {
            let mut i = Img::new("1.9", 2, 2, z, pixels(2, 2, k as i32));
            i.thickness = Some(1.0);
            (format!("s{k}"), i)
        })
        .collect();
    for (n, i) in &imgs {
        t.write(n, &dicom_file(i));
    }
    let scan = open(t.path()).unwrap();
    assert_eq!(scan.volume.spacing()[2], 2.0);
    let w = scan.warnings.join("\n");
    assert!(w.contains("gap: s2 and s3 are 6.000 mm apart"), "{w}");
    assert!(w.contains("not imaged"), "{w}");
    // Uneven without a gap.
    let t = TempDir::new("dcm-uneven");
    for (k, z) in [0.0, 2.0, 4.0, 6.6, 8.6].iter().enumerate() {
        t.write(
            &format!("u{k}"),
            &dicom_file(&Img::new("1.9", 2, 2, *z, pixels(2, 2, 0))),
        );
    }
    let scan = open(t.path()).unwrap();
    assert!(
        scan.warnings.iter().any(|w| w.contains("uneven")),
        "{:?}",
        scan.warnings
    );
    // Positions rounded to 0.1 mm in a regular series: no warning.
    let t = TempDir::new("dcm-rounded");
    for k in 0..10 {
        let z = (k as f64 * 6.97 * 10.0).round() / 10.0;
        t.write(
            &format!("r{k}"),
            &dicom_file(&Img::new("1.9", 2, 2, z, pixels(2, 2, 0))),
        );
    }
    let scan = open(t.path()).unwrap();
    assert!(scan.warnings.is_empty(), "{:?}", scan.warnings);
    assert!((scan.volume.spacing()[2] - 62.7 / 9.0).abs() < 1e-9);
}

#[test]
fn oblique_series_is_resampled_by_open_lps() {
    let t = TempDir::new("dcm-oblique");
    let a = 20f64.to_radians();
    let (r, c) = (6usize, 6usize);
    for k in 0..6 {
        let mut img = Img::new("1.5", r as u16, c as u16, 0.0, vec![100; r * c]);
        // Rows along +x, columns tilted 20° from +y toward +z; slices along the normal.
        img.iop = [1.0, 0.0, 0.0, 0.0, a.cos(), a.sin()];
        img.spacing = [1.0, 1.0];
        let n = [0.0, -a.sin(), a.cos()];
        img.ipp = [0.0, n[1] * k as f64, n[2] * k as f64];
        t.write(&format!("o{k}"), &dicom_file(&img));
    }
    let scan = open(t.path()).unwrap();
    assert!(scan.is_oblique());
    let e = scan.to_lps().unwrap_err();
    assert!(e.to_string().contains("oblique"), "{e}");
    let vol = open_lps(t.path()).unwrap();
    assert_eq!(vol.spacing(), [1.0; 3]);
    // Bounding box: x 5 mm; y and z 5·(cos 20° + sin 20°) ≈ 6.4 mm → 8 voxels.
    assert_eq!(vol.dims(), [6, 8, 8]);
    let (lo, hi) = vol.value_range();
    assert_eq!(hi, 100.0);
    assert_eq!(lo, 100.0, "background = the source minimum");
    // A non-constant source: the resampled centre sample equals the source centre.
    let t = TempDir::new("dcm-oblique2");
    for k in 0..5 {
        let mut img = Img::new(
            "1.5",
            5,
            5,
            0.0,
            (0..25).map(|i| i * 10 + k * 300).collect(),
        );
        img.iop = [1.0, 0.0, 0.0, 0.0, a.cos(), a.sin()];
        img.spacing = [1.0, 1.0];
        img.ipp = [0.0, -a.sin() * k as f64, a.cos() * k as f64];
        t.write(&format!("o{k}"), &dicom_file(&img));
    }
    let scan = open(t.path()).unwrap();
    let vol = scan.to_lps_resampled().unwrap();
    let d = vol.dims();
    assert!(d.iter().all(|n| n % 2 == 1), "{d:?}");
    let centre = vol.get(d[0] / 2, d[1] / 2, d[2] / 2);
    assert!((centre - scan.volume.get(2, 2, 2)).abs() < 1e-3, "{centre}");
}

#[test]
fn mixed_series_are_refused_unless_one_is_chosen() {
    let t = TempDir::new("dcm-mixed");
    for k in 0..3 {
        t.write(
            &format!("a{k}"),
            &dicom_file(&Img::new("1.2.840.111", 2, 2, k as f64, pixels(2, 2, k))),
        );
        t.write(
            &format!("b{k}"),
            &dicom_file(&Img::new("1.2.840.222", 3, 3, k as f64, pixels(3, 3, k))),
        );
    }
    let e = open(t.path()).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("1.2.840.111") && msg.contains("1.2.840.222"),
        "{msg}"
    );
    assert!(msg.contains("--series"), "{msg}");
    let series = dicom::list_series(t.path()).unwrap();
    assert_eq!(series.len(), 2);
    assert_eq!(series[0].files.len(), 3);
    let opts = OpenOptions {
        series: Some("1.2.840.222".into()),
        ..Default::default()
    };
    let scan = fvr_volume::open_with(t.path(), &opts).unwrap();
    assert_eq!(scan.volume.dims(), [3, 3, 3]);
    let opts = OpenOptions {
        series: Some("9.9".into()),
        ..Default::default()
    };
    let e = fvr_volume::open_with(t.path(), &opts).unwrap_err();
    assert!(
        e.to_string()
            .contains("no series with SeriesInstanceUID 9.9"),
        "{e}"
    );
}

#[track_caller]
fn expect_err(r: Result<fvr_volume::Scan, VolumeError>, file: &Path, needle: &str) {
    expect_format(r, file, needle)
}

#[test]
fn hostile_dicom_input() {
    let t = TempDir::new("dcm-hostile");
    // A folder without DICOM files.
    let empty = TempDir::new("dcm-none");
    empty.write("readme.txt", b"not a scan");
    expect_err(open(empty.path()), empty.path(), "no DICOM image file");
    let img = Img::new("1.2", 4, 4, 0.0, pixels(4, 4, 0));
    let good = dicom_file(&img);
    let px_at = good.len() - 32 - 4; // the OW length field of the pixel data
                                     // Pixel data claiming 4 GiB in a small file: refused before any allocation.
    let mut b = good.clone();
    b[px_at..px_at + 4].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    let p = t.write("huge.dcm", &b);
    let r = bounded(|| open(&p));
    expect_err(r, &p, "claims");
    // Truncated pixel data.
    let p = t.write("short.dcm", &good[..good.len() - 10]);
    expect_err(open(&p), &p, "truncated");
    // An element in the middle claiming more than the file.
    let mut b = good.clone();
    let at = b
        .windows(4)
        .position(|w| w == [0x08, 0x00, 0x3E, 0x10])
        .unwrap();
    b[at + 6..at + 8].copy_from_slice(&0xFFF0u16.to_le_bytes());
    let p = t.write("mid.dcm", &b);
    expect_err(open(&p), &p, "remain");
    // Compressed transfer syntax.
    let mut b = good.clone();
    let ts = b"1.2.840.10008.1.2.1\0";
    let at = b.windows(ts.len()).position(|w| w == ts).unwrap();
    b[at..at + ts.len()].copy_from_slice(b"1.2.840.10008.1.2.5\0");
    // Encapsulated: undefined length.
    b[px_at..px_at + 4].copy_from_slice(&0xFFFF_FFFFu32.to_le_bytes());
    let p = t.write("rle.dcm", &b);
    expect_err(open(&p), &p, "RLE Lossless");
    // Zero rows.
    let mut z = img.clone();
    z.rows = 0;
    z.pixels.clear();
    let p = t.write("zero.dcm", &dicom_file(&z));
    expect_err(open(&p), &p, "invalid");
    // Not DICOM at all, named .dcm.
    let p = t.write("fake.dcm", b"hello world");
    expect_err(open(&p), &p, "not a DICOM file");
    // Two images at the same position.
    let t2 = TempDir::new("dcm-dup");
    t2.write("x1", &good);
    t2.write("x2", &good);
    let r = open(t2.path());
    assert!(r.unwrap_err().to_string().contains("same position"));
}

/// ISSUE 14: an element whose VR the standard does not define is read with a 4-byte length
/// (as the DICOM library reads it), and that length is checked against the file before the
/// library can allocate it; rescale fields with no meaning are refused with the field named.
#[test]
fn unknown_vrs_and_meaningless_rescale_fields_are_refused() {
    let t = TempDir::new("dcm-vr");
    let img = Img::new("1.2", 4, 4, 0.0, pixels(4, 4, 0));
    let good = dicom_file(&img);
    // ImagePositionPatient (0020,0032) DS → "XX", and the byte 11 into the element (the top
    // byte of a long length) set to 0xF0: a claim of ≥ 4 GB in a small file.
    let mut b = good.clone();
    let at = b
        .windows(6)
        .position(|w| w == [0x20, 0x00, 0x32, 0x00, b'D', b'S'])
        .expect("the IPP element");
    b[at + 4..at + 6].copy_from_slice(b"XX");
    b[at + 11] = 0xF0;
    let p = t.write("vr.dcm", &b);
    let r = bounded(|| open(&p));
    expect_err(r, &p, "claims");
    for (m, c, field) in [
        (f64::NAN, 0.0, "RescaleSlope"),
        (0.0, 0.0, "RescaleSlope"),
        (1.0, f64::INFINITY, "RescaleIntercept"),
    ] {
        let mut i = img.clone();
        i.slope = Some((m, c));
        let p = t.write("rescale.dcm", &dicom_file(&i));
        expect_err(open(&p), &p, field);
    }
}

/// Fuzz finding (dicom_series, ISSUE 14 item 8): a file meta group length (0002,0000) longer
/// than the group made the DICOM library read the meta group into the data set and then
/// allocate a 3.8 GB element from the bytes after the pixel data. The walk now refuses a group
/// length that disagrees with the group's elements.
#[test]
fn a_meta_group_length_that_disagrees_with_the_group_is_refused() {
    let t = TempDir::new("dcm-group-length");
    let img = Img::new("1.2", 4, 4, 0.0, pixels(4, 4, 0));
    let good = dicom_file(&img);
    assert!(open(&t.write("good.dcm", &good)).is_ok());
    // (0002,0000) UL is the first element after "DICM": its value at bytes 140..144.
    let declared = u32::from_le_bytes(good[140..144].try_into().unwrap());
    for wrong in [declared + 200, declared - 6] {
        let mut b = good.clone();
        b[140..144].copy_from_slice(&wrong.to_le_bytes());
        let p = t.write(&format!("len-{wrong}.dcm"), &b);
        expect_err(open(&p), &p, "file meta group length");
    }
    // The fuzzer's own file.
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz/dicom-meta-group-length-too-long.dcm");
    expect_err(open(&p), &p, "file meta group length");
    expect_format(
        fvr_volume::describe(&p, &Default::default()),
        &p,
        "file meta group length",
    );
}

/// Fuzz finding (dicom_series): an SL element of length 67 put the DICOM library, which reads
/// binary values whole, out of step with fvr's length walk, and it then allocated 842 MB for
/// an element the walk never saw. Lengths that are odd, or not a multiple of a binary VR's
/// value size, are refused.
#[test]
fn element_lengths_that_do_not_fit_their_vr_are_refused() {
    let t = TempDir::new("dcm-odd-length");
    let img = Img::new("1.2", 4, 4, 0.0, pixels(4, 4, 0));
    let good = dicom_file(&img);
    // (0028,0103) US 2: make its length 3, with one more value byte.
    let at = good
        .windows(6)
        .position(|w| w == [0x28, 0x00, 0x03, 0x01, b'U', b'S'])
        .unwrap();
    let mut b = good.clone();
    b[at + 6..at + 8].copy_from_slice(&3u16.to_le_bytes());
    b.insert(at + 10, 0);
    let p = t.write("odd.dcm", &b);
    expect_err(open(&p), &p, "has length 3, odd");
    // The fuzzer's file.
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz/dicom-sl-length-not-multiple-of-4.dcm");
    expect_err(open(&p), &p, "not a multiple of 4 (its VR SL");
}

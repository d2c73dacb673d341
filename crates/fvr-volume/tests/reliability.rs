//! ISSUE 14's reader findings, each a regression test: NaN and ±Inf samples are refused (or
//! replaced on request, or described), data files a header names stay inside its folder unless
//! allowed, and bad geometry or scaling fields are refused with the field named or, where a
//! standard defines a fallback, applied with a warning.

mod common;

use std::fs;

use common::*;
use fvr_volume::{
    describe, fvol, metaimage, nifti, nrrd, open_with, NonFiniteVoxels, OpenOptions, Samples,
    Volume, VolumeError,
};

const N: usize = 16;

/// A 16³ volume of ones with `bad` at voxel (3, 5, 7).
fn ones_with(bad: f32) -> Volume {
    let mut v = Volume::new([N; 3], [1.0; 3], vec![1.0; N * N * N]).unwrap();
    let i = v.index(3, 5, 7);
    v.data_mut()[i] = bad;
    v
}

fn opts(non_finite: NonFiniteVoxels) -> OpenOptions {
    OpenOptions {
        non_finite,
        ..Default::default()
    }
}

#[test]
fn non_finite_voxels_are_refused_with_their_count_and_first_voxel() {
    let t = TempDir::new("rel-nan");
    type Writer = fn(&std::path::Path, &Volume) -> Result<(), VolumeError>;
    let writers: [(&str, Writer); 3] = [
        ("v.nrrd", nrrd::write),
        ("v.nii", nifti::write),
        ("v.mha", metaimage::write),
    ];
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        for (name, write) in writers {
            let p = t.join(name);
            write(&p, &ones_with(bad)).unwrap();
            let r = open_with(&p, &OpenOptions::default());
            expect_format(r, &p, "1 non-finite sample");
            let msg = open_with(&p, &OpenOptions::default())
                .unwrap_err()
                .to_string();
            assert!(msg.contains("voxel (3, 5, 7)"), "{msg}");
            assert!(msg.contains("--nan-as"), "{msg}");
            // Replaced on request, with a warning; the rest untouched.
            let scan = open_with(&p, &opts(NonFiniteVoxels::Replace(-2.0))).unwrap();
            let d = scan.volume.data();
            assert_eq!(d[scan.volume.index(3, 5, 7)], -2.0);
            assert_eq!(d.iter().filter(|&&v| v == 1.0).count(), N * N * N - 1);
            assert!(scan.warnings.iter().any(|w| w.contains("replaced by -2")));
            assert_eq!(scan.non_finite.map(|c| c.count()), Some(1));
            // Described as read (for `fvr info`).
            let scan = open_with(&p, &opts(NonFiniteVoxels::Keep)).unwrap();
            let c = scan.non_finite.expect("census");
            assert_eq!((c.count(), c.first_voxel([N; 3])), (1, [3, 5, 7]));
            assert_eq!(c.nan, bad.is_nan() as u64);
        }
    }
    // A replacement must itself be finite.
    let p = t.join("v.nrrd");
    assert!(matches!(
        open_with(&p, &opts(NonFiniteVoxels::Replace(f32::NAN))),
        Err(VolumeError::Invalid(_))
    ));
}

#[test]
fn finite_values_beyond_f32_are_refused_as_non_finite() {
    let t = TempDir::new("rel-big");
    // A double NRRD of 1e300: finite in the file, ±Inf as f32.
    let mut raw = Vec::new();
    for i in 0..8 {
        raw.extend_from_slice(&(if i == 6 { -1e300f64 } else { 1e300 }).to_le_bytes());
    }
    let mut f =
        b"NRRD0004\ntype: double\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: raw\n\n"
            .to_vec();
    f.extend_from_slice(&raw);
    let p = t.write("big.nrrd", &f);
    expect_format(
        open_with(&p, &OpenOptions::default()),
        &p,
        "8 non-finite samples",
    );
    // NIfTI scl_slope 3e38 scaling samples of 2 past f32's range.
    let v = Volume::new([2, 2, 2], [1.0; 3], vec![2.0; 8]).unwrap();
    let p = t.join("slope.nii");
    nifti::write(&p, &v).unwrap();
    let mut b = fs::read(&p).unwrap();
    b[112..116].copy_from_slice(&3e38f32.to_le_bytes());
    fs::write(&p, &b).unwrap();
    expect_format(
        open_with(&p, &OpenOptions::default()),
        &p,
        "8 non-finite samples",
    );
}

#[test]
fn a_volume_store_holding_a_nan_is_refused_on_every_read_path() {
    let t = TempDir::new("rel-fvol");
    let p = t.join("v.fvol");
    let vol = ones_with(f32::NAN);
    fvol::write(&p, &vol, &fvol::StoreInfo::default()).unwrap();
    let r = fvol::FvolReader::open(&p).unwrap();
    let mut planes = vec![0f32; N * N * N];
    expect_format(r.read_planes(0..N, &mut planes), &p, "non-finite");
    // Planes without it read fine: the check is of the samples read.
    let mut plane = vec![0f32; N * N];
    r.read_planes(0..1, &mut plane).unwrap();
    expect_format(r.read_volume(), &p, "non-finite");
    expect_format(fvol::read(&p).map(|_| ()), &p, "non-finite");
}

#[test]
fn data_files_outside_the_header_folder_need_an_opt_in() {
    let t = TempDir::new("rel-paths");
    fs::create_dir(t.join("scan")).unwrap();
    fs::create_dir(t.join("scan/sub")).unwrap();
    let raw: Vec<u8> = (0..8u8).collect();
    t.write("outside.raw", &raw);
    t.write("scan/sub/inside.raw", &raw);
    let abs = t.join("outside.raw");
    let nhdr = |df: &str| {
        format!(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: {df}\n\n"
        )
    };
    let allow = OpenOptions {
        allow_external_data: true,
        ..Default::default()
    };
    for df in [
        "../outside.raw",
        abs.to_str().unwrap(),
        "sub/../../outside.raw",
    ] {
        let p = t.write("scan/a.nhdr", nhdr(df).as_bytes());
        expect_format(
            open_with(&p, &OpenOptions::default()),
            &p,
            "outside the header's folder",
        );
        let scan = open_with(&p, &allow).unwrap();
        assert_eq!(scan.volume.data()[7], 7.0);
        // The reader called directly refuses too.
        expect_format(nrrd::read(&p), &p, "outside");
    }
    // Inside, relative or absolute, is read without any flag.
    for df in [
        "sub/inside.raw".to_string(),
        t.join("scan/sub/inside.raw").display().to_string(),
    ] {
        let p = t.write("scan/b.nhdr", nhdr(&df).as_bytes());
        assert_eq!(
            open_with(&p, &OpenOptions::default())
                .unwrap()
                .volume
                .data()[7],
            7.0
        );
    }
    // A symbolic link inside the folder pointing out of it is outside.
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(&abs, t.join("scan/link.raw")).unwrap();
        let p = t.write("scan/c.nhdr", nhdr("link.raw").as_bytes());
        expect_format(open_with(&p, &OpenOptions::default()), &p, "outside");
    }
    // MetaImage's ElementDataFile, single and list forms.
    for df in ["../outside.raw", "LIST 3D\n../outside.raw"] {
        let h = format!(
            "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = {df}\n"
        );
        let p = t.write("scan/m.mhd", h.as_bytes());
        expect_format(
            open_with(&p, &OpenOptions::default()),
            &p,
            "outside the header's folder",
        );
        assert_eq!(open_with(&p, &allow).unwrap().volume.data()[7], 7.0);
    }
}

#[test]
fn bad_geometry_and_scaling_fields_are_refused_or_warned() {
    let t = TempDir::new("rel-fields");
    let raw: Vec<u8> = (0..8u8).collect();
    let nrrd_with = |extra: &str| {
        let mut f =
            format!("NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n{extra}\n")
                .into_bytes();
        f.extend_from_slice(&raw);
        f
    };
    // NRRD: a NaN spacing means "unknown" in the NRRD standard: 1 with a warning.
    let p = t.write("s.nrrd", &nrrd_with("spacings: nan 2 3\n"));
    let scan = open_with(&p, &OpenOptions::default()).unwrap();
    assert_eq!(scan.volume.spacing(), [1.0, 2.0, 3.0]);
    assert!(
        scan.warnings
            .iter()
            .any(|w| w.contains("spacings") && w.contains("NaN")),
        "{:?}",
        scan.warnings
    );
    // No spacings field at all is the same fallback but nothing to warn about.
    let p = t.write("n.nrrd", &nrrd_with(""));
    assert!(open_with(&p, &OpenOptions::default())
        .unwrap()
        .warnings
        .is_empty());
    // NRRD: a NaN or infinite origin has no fallback.
    for o in ["(nan,0,0)", "(0,inf,0)"] {
        let p = t.write(
            "o.nrrd",
            &nrrd_with(&format!(
                "space: LPS\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nspace origin: {o}\n"
            )),
        );
        expect_format(open_with(&p, &OpenOptions::default()), &p, "space origin");
    }
    // MetaImage: NaN in Offset, ElementSpacing, TransformMatrix.
    for (field, value) in [
        ("Offset", "nan 0 0"),
        ("ElementSpacing", "1 NaN 1"),
        ("TransformMatrix", "1 0 0 0 inf 0 0 0 1"),
    ] {
        let mut h = format!(
            "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n{field} = {value}\nElementDataFile = LOCAL\n"
        )
        .into_bytes();
        h.extend_from_slice(&raw);
        let p = t.write("f.mha", &h);
        expect_format(open_with(&p, &OpenOptions::default()), &p, field);
    }
    // NIfTI: a NaN scl_slope and a NaN quaternion fall back as nifti1_io does, with warnings.
    let v = Volume::new([2, 2, 2], [1.0; 3], vec![3.0; 8]).unwrap();
    let p = t.join("q.nii");
    nifti::write(&p, &v).unwrap();
    let mut b = fs::read(&p).unwrap();
    b[112..116].copy_from_slice(&f32::NAN.to_le_bytes()); // scl_slope
    b[252..254].copy_from_slice(&1i16.to_le_bytes()); // qform_code
    b[256..260].copy_from_slice(&f32::NAN.to_le_bytes()); // quatern_b
    fs::write(&p, &b).unwrap();
    let scan = open_with(&p, &OpenOptions::default()).unwrap();
    assert_eq!(scan.volume.data()[0], 3.0, "unscaled");
    let w = scan.warnings.join(" | ");
    assert!(w.contains("scl_slope") && w.contains("qform_code"), "{w}");
}

/// `describe` streams the samples (for `fvr info`) and reports what a full read finds: the
/// same range and non-finite census, for every writer and every NRRD encoding.
#[test]
fn describe_reports_what_a_full_read_finds() {
    let t = TempDir::new("rel-describe");
    let vals: Vec<f32> = (0..N * N * N)
        .map(|i| (i % 23) as f32 * 0.5 - 4.0)
        .collect();
    let mut with_nan = vals.clone();
    with_nan[N * N * 5 + 7] = f32::NAN;
    with_nan[N * N * 9] = f32::NEG_INFINITY;
    let mut files = Vec::new();
    for (i, data) in [&vals, &with_nan].into_iter().enumerate() {
        let v = Volume::new([N; 3], [0.5, 1.0, 2.0], data.clone()).unwrap();
        for (name, write) in [
            ("v.nrrd", nrrd::write as fn(&std::path::Path, &Volume) -> _),
            ("v.nii", nifti::write),
            ("v.mha", metaimage::write),
        ] {
            let p = t.join(format!("{i}-{name}"));
            write(&p, &v).unwrap();
            files.push(p);
        }
        let head = |enc: &str| {
            format!(
                "NRRD0004\ntype: float\ndimension: 3\nsizes: {N} {N} {N}\nendian: little\n\
                 encoding: {enc}\n\n"
            )
        };
        let text: String = data.iter().map(|v| format!("{v} ")).collect();
        for (enc, body) in [
            ("gzip", gzip(&f32_le(data))),
            ("ascii", text.into_bytes()),
            (
                "hex",
                f32_le(data)
                    .iter()
                    .map(|b| format!("{b:02x}"))
                    .collect::<String>()
                    .into_bytes(),
            ),
        ] {
            let p = t.join(format!("{i}-{enc}.nrrd"));
            fs::write(&p, cat(&[head(enc).as_bytes(), &body])).unwrap();
            files.push(p);
        }
    }
    for p in &files {
        let full = open_with(p, &opts(NonFiniteVoxels::Keep)).unwrap();
        let d = describe(p, &OpenOptions::default()).unwrap();
        let name = p.display();
        assert_eq!(
            d.volume.stats,
            fvr_core::SampleStats::of(full.volume.data()),
            "{name}"
        );
        assert_eq!(d.volume.stats.count, (N * N * N) as u64, "{name}");
        assert_eq!(d.non_finite, full.non_finite, "{name}");
        assert_eq!(d.warnings, full.warnings, "{name}");
        assert_eq!(d.volume.dims(), [N; 3], "{name}");
        assert_eq!(Samples::spacing(&d.volume), full.volume.spacing(), "{name}");
        assert_eq!(d.index_to_world, full.index_to_world, "{name}");
    }
    // The census: found in the files holding the NaN, absent from the others.
    let found = files.iter().filter(|p| {
        describe(p, &OpenOptions::default())
            .unwrap()
            .non_finite
            .is_some_and(|c| (c.nan, c.inf, c.first) == (1, 1, (N * N * 5 + 7) as u64))
    });
    assert_eq!(found.count(), files.len() / 2);
    // A header claiming more samples than the data holds is still refused, naming the file.
    let p = t.join("short.nrrd");
    let body = gzip(&f32_le(&vals[..100]));
    let head = format!(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: {N} {N} {N}\nendian: little\n\
         encoding: gzip\n\n"
    );
    fs::write(&p, cat(&[head.as_bytes(), &body])).unwrap();
    expect_format(describe(&p, &OpenOptions::default()), &p, "ends after");
}

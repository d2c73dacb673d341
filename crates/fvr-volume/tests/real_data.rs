//! Reads the real scans in `../shared/data` (see its README.md). Each test prints a skip
//! message and passes when the folder is absent.

use std::path::PathBuf;

use fvr_volume::{open, open_lps, ScalarType, Space};

fn data(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/"
    ))
    .join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn ct_chest_nrrd() {
    let Some(p) = data("ctchest/CTChest4.nrrd") else {
        return;
    };
    let scan = open(&p).unwrap();
    assert_eq!(scan.reader, "nrrd");
    assert_eq!(scan.scalar_type, ScalarType::I32);
    assert_eq!(scan.type_name, "int");
    assert_eq!(scan.space, Space::LPS);
    assert_eq!(scan.volume.dims(), [128, 128, 34]);
    let s = scan.volume.spacing();
    assert!(
        close(s[0], 3.047, 1e-3) && close(s[1], 3.047, 1e-3) && close(s[2], 10.0, 1e-9),
        "{s:?}"
    );
    // Negative x and y directions in LPS.
    assert!(scan.index_to_world[0][0] < 0.0 && scan.index_to_world[1][1] < 0.0);
    assert!(scan.index_to_world[2][2] > 0.0);
    assert!(close(scan.origin[0], 193.096, 1e-3) && close(scan.origin[2], -340.25, 1e-3));
    let (lo, hi) = scan.volume.value_range();
    println!("CTChest4.nrrd value range {lo} .. {hi}");
    assert_eq!((lo, hi), (-3024.0, 3070.0));

    // In LPS both x and y are flipped; z stays.
    let map = scan.lps_mapping().unwrap();
    assert_eq!(map.source_axis, [0, 1, 2]);
    assert_eq!(map.flipped, [true, true, false]);
    let lps = open_lps(&p).unwrap();
    assert_eq!(lps.dims(), [128, 128, 34]);
    assert_eq!(lps.get(0, 0, 0), scan.volume.get(127, 127, 0));
    assert_eq!(lps.get(5, 7, 9), scan.volume.get(122, 120, 9));
    assert_eq!(lps.value_range(), (lo, hi));
}

#[test]
fn anatomical_nifti_big_endian() {
    let Some(p) = data("nifti-small/anatomical.nii") else {
        return;
    };
    let scan = open(&p).unwrap();
    assert_eq!(scan.reader, "nifti");
    assert_eq!(scan.scalar_type, ScalarType::I16);
    assert_eq!(scan.volume.dims(), [33, 41, 25]);
    assert_eq!(scan.volume.spacing(), [2.0, 2.0, 2.0]);
    assert_eq!(scan.space, Space::RAS);
    assert!(scan.fields.iter().any(|(k, v)| k == "endian" && v == "big"));
    // sform: diag(-2, 2, 2), offset (32, -40, -16).
    assert_eq!(
        scan.index_to_world,
        [[-2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]
    );
    assert_eq!(scan.origin, [32.0, -40.0, -16.0]);
    let (lo, hi) = scan.volume.value_range();
    println!("anatomical.nii value range {lo} .. {hi}");
    // Not in the README; measured here and independently with a Python script.
    assert_eq!((lo, hi), (-610.0, 30393.0));
    assert!(scan.volume.data().iter().all(|v| v.fract() == 0.0));
    // RAS x = -2 means toward Left (kept); y = +2 means Anterior (flipped for P); z S (kept).
    let map = scan.lps_mapping().unwrap();
    assert_eq!(map.flipped, [false, true, false]);
    let lps = scan.to_lps().unwrap();
    assert_eq!(lps.get(3, 0, 4), scan.volume.get(3, 40, 4));
}

#[test]
fn brain_metaimage_detached() {
    let Some(p) = data("metaimage/BrainProtonDensity3Slices.mha") else {
        return;
    };
    let scan = open(&p).unwrap();
    assert_eq!(scan.reader, "metaimage");
    assert_eq!(scan.scalar_type, ScalarType::U8);
    assert_eq!(scan.type_name, "MET_UCHAR");
    assert_eq!(scan.volume.dims(), [181, 217, 3]);
    assert_eq!(scan.volume.spacing(), [1.0, 1.0, 1.0]);
    assert_eq!(scan.space, Space::LPS);
    assert_eq!(scan.files.len(), 2);
    let (lo, hi) = scan.volume.value_range();
    println!("BrainProtonDensity3Slices.mha value range {lo} .. {hi}");
    // Not in the README; measured here and independently with a Python script.
    assert_eq!((lo, hi), (0.0, 250.0));
    let lps = open_lps(&p).unwrap();
    assert_eq!(lps.data(), scan.volume.data());
}

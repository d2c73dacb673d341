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

#[test]
fn mr_brain_dicom_series() {
    let Some(p) = data("mr-brain-series") else {
        return;
    };
    let scan = open(&p).unwrap();
    assert_eq!(scan.reader, "dicom");
    assert_eq!(scan.scalar_type, ScalarType::I16);
    assert_eq!(scan.space, Space::LPS);
    assert_eq!(scan.files.len(), 20);
    assert_eq!(scan.volume.dims(), [256, 256, 20]);
    let s = scan.volume.spacing();
    assert!(
        close(s[0], 0.859375, 1e-9) && close(s[1], 0.859375, 1e-9),
        "{s:?}"
    );
    // "slices ~7 mm apart": 133.01 mm from the first to the last of 20 positions.
    assert!(close(s[2], 7.0, 0.01), "{s:?}");
    let (lo, hi) = scan.volume.value_range();
    println!(
        "mr-brain-series value range {lo} .. {hi}; warnings {:#?}",
        scan.warnings
    );
    // Not in the README; measured here and independently with numpy on the raw pixel bytes.
    assert_eq!((lo, hi), (0.0, 1059.0));
    // 5 mm slices 7 mm apart: reported; positions rounded to 0.1 mm: no "uneven" warning.
    assert!(
        scan.warnings.iter().any(|w| w.contains("not imaged")),
        "{:?}",
        scan.warnings
    );
    assert!(!scan
        .warnings
        .iter()
        .any(|w| w.contains("uneven") || w.contains("gap:")));
    // Axial oblique (7.7° about x): refused by to_lps, resampled by open_lps.
    assert!(scan.is_oblique());
    assert!(scan.to_lps().is_err());
    let lps = open_lps(&p).unwrap();
    assert_eq!(lps.spacing(), [0.859375; 3]);
    assert_eq!(lps.dims(), [256, 275, 189]);
    // Superior is +z: the head's cross-section shrinks toward the vertex, so the top third of
    // the resampled volume holds less signal than the middle third.
    let d = lps.dims();
    let slab = |k0: usize, k1: usize| -> f64 {
        (k0..k1)
            .flat_map(|k| (0..d[1]).flat_map(move |j| (0..d[0]).map(move |i| (i, j, k))))
            .map(|(i, j, k)| lps.get(i, j, k) as f64)
            .sum()
    };
    let (mid, top) = (slab(d[2] / 3, 2 * d[2] / 3), slab(2 * d[2] / 3, d[2]));
    println!("mr signal middle third {mid:.3e}, top third {top:.3e}");
    assert!(top < mid);
}

#[test]
fn ct_tiny_dicom_series() {
    let Some(p) = data("ct-tiny-series") else {
        return;
    };
    let scan = open(&p).unwrap();
    assert_eq!(scan.reader, "dicom");
    assert_eq!(scan.volume.dims(), [16, 16, 4]);
    let s = scan.volume.spacing();
    assert!(
        close(s[0], 0.488281, 1e-6) && close(s[1], 0.488281, 1e-6),
        "{s:?}"
    );
    // Positions -99.48, 103.02, 104.27, 105.52: median step 1.25 mm and a 202.5 mm gap.
    assert!(close(s[2], 1.25, 1e-4), "{s:?}");
    assert!(
        scan.warnings.iter().any(|w| w.contains("gap")),
        "{:?}",
        scan.warnings
    );
    let (lo, hi) = scan.volume.value_range();
    println!("ct-tiny-series value range {lo} .. {hi} (HU, intercept -1024 applied)");
    assert_eq!((lo, hi), (-981.0, 1489.0));
    assert_eq!(scan.files[0].file_name().unwrap(), "17106");
    assert!(!scan.is_oblique());
}

/// CTChest4 has negative x and y space directions. After LPS orientation the patient's back is
/// +y: the dense spine lies posterior to the body's centre, and the table (a separate
/// structure below the back) is the most posterior thing in the image.
#[test]
fn ct_chest_is_the_right_way_up_in_lps() {
    let Some(p) = data("ctchest/CTChest4.nrrd") else {
        return;
    };
    let v = open_lps(&p).unwrap();
    let d = v.dims();
    let (mut body, mut nb) = (0.0, 0.0);
    let (mut spine, mut ns) = (0.0, 0.0);
    let mut max_y = 0;
    for k in 0..d[2] {
        for j in 0..d[1] {
            for i in 0..d[0] {
                let x = v.get(i, j, k);
                if x > -400.0 {
                    body += j as f64;
                    nb += 1.0;
                    max_y = max_y.max(j);
                }
                // Bone near the midline (the spine and sternum; the spine dominates).
                if x > 300.0 && (d[0] * 7 / 16..d[0] * 9 / 16).contains(&i) {
                    spine += j as f64;
                    ns += 1.0;
                }
            }
        }
    }
    let (body, spine) = (body / nb, spine / ns);
    println!("CTChest4 LPS: body centre y {body:.1}, midline bone y {spine:.1}, last y {max_y}");
    assert!(spine > body + 15.0, "spine {spine} vs body {body}");
    assert!(max_y as f64 > spine + 20.0);
    // Between the back and the table there is (nearly) empty space.
    let row = |j: usize| {
        (0..d[2])
            .flat_map(|k| (0..d[0]).map(move |i| (i, k)))
            .filter(|&(i, k)| v.get(i, j, k) > -200.0)
            .count()
    };
    let gap = (spine as usize..max_y).map(row).min().unwrap();
    assert!(gap < 20, "no gap between back and table: {gap}");
}

/// anatomical.nii is big-endian with an sform diag(-2, 2, 2). After LPS orientation:
/// superior is +z — the interhemispheric fissure (dark midline CSF) opens at the vertex, so the
/// midline is much darker than the hemispheres in the top slices, less so in the bottom ones;
/// anterior is −y — the frontal horns of the lateral ventricles diverge toward the front, so
/// the dark ventricle band is wide at small y and narrow behind it.
#[test]
fn nifti_brain_is_the_right_way_up_in_lps() {
    let Some(p) = data("nifti-small/anatomical.nii") else {
        return;
    };
    let v = open_lps(&p).unwrap();
    let d = v.dims();
    assert_eq!(d, [33, 41, 25]);
    // Mean over y of each (x, z).
    let prof = |i: usize, k: usize| (0..d[1]).map(|j| v.get(i, j, k) as f64).sum::<f64>();
    let contrast = |k: usize| {
        let mid = (14..19).map(|i| prof(i, k)).fold(f64::INFINITY, f64::min);
        let lat = (6..11).chain(22..27).map(|i| prof(i, k)).sum::<f64>() / 10.0;
        mid / lat
    };
    let top = (22..25).map(contrast).sum::<f64>() / 3.0;
    let bottom = (0..3).map(contrast).sum::<f64>() / 3.0;
    println!("midline/lateral: top {top:.3}, bottom {bottom:.3}");
    assert!(top < 0.7 && top < bottom - 0.2);
    // Frontal horns: spread (in x) of dark voxels per y row in the central slices.
    let mut sorted = v.data().to_vec();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let med = sorted[sorted.len() / 2];
    let spread = |j: usize| {
        let mut total = 0.0;
        for k in 10..13 {
            let xs: Vec<usize> = (8..26).filter(|&i| v.get(i, j, k) < 0.5 * med).collect();
            if xs.len() > 1 {
                total += (xs[xs.len() - 1] - xs[0]) as f64;
            }
        }
        total / 3.0
    };
    let front = (5..10).map(spread).sum::<f64>() / 5.0;
    let behind = (11..16).map(spread).sum::<f64>() / 5.0;
    println!("ventricle spread: front {front:.1}, behind {behind:.1}");
    assert!(front > 2.0 * behind, "front {front} behind {behind}");
}

/// Every real volume survives a trip through a volume store unchanged.
#[test]
fn every_real_volume_round_trips_through_a_store() {
    let Some(_) = data("") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("fvr-real-fvol-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for rel in [
        "ctchest/CTChest4.nrrd",
        "nifti-small/anatomical.nii",
        "metaimage/BrainProtonDensity3Slices.mha",
        "ct-tiny-series",
        "mr-brain-series",
    ] {
        let Some(p) = data(rel) else { continue };
        let scan = open(&p).unwrap();
        let info = fvr_volume::fvol::StoreInfo::from_scan(&scan);
        let vol = scan.to_lps_resampled().unwrap();
        let out = dir.join("v.fvol");
        let h = fvr_volume::fvol::write(&out, &vol, &info).unwrap();
        assert_eq!(open_lps(&out).unwrap(), vol, "{rel}");
        assert_eq!(h.values("source").count(), scan.files.len());
        let (lo, hi) = scan.volume.value_range();
        assert_eq!(h.original_range, [lo as f64, hi as f64]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `describe` (which streams the samples) reports exactly what `open` reads, on every reader
/// the shared scans exercise.
#[test]
fn describe_agrees_with_open_on_the_shared_scans() {
    use fvr_volume::{describe, OpenOptions, Samples};
    for rel in [
        "ctchest/CTChest4.nrrd",
        "nifti-small/anatomical.nii",
        "metaimage/BrainProtonDensity3Slices.mha",
        "ct-tiny-series",
    ] {
        let Some(p) = data(rel) else {
            continue;
        };
        let full = open(&p).unwrap();
        let d = describe(&p, &OpenOptions::default()).unwrap();
        let stats = fvr_core::SampleStats::of(full.volume.data());
        assert_eq!(d.volume.stats, stats, "{rel}");
        assert_eq!(d.volume.value_range(), full.volume.value_range(), "{rel}");
        assert_eq!(d.volume.dims(), full.volume.dims(), "{rel}");
        assert_eq!(Samples::spacing(&d.volume), full.volume.spacing(), "{rel}");
        assert_eq!(d.index_to_world, full.index_to_world, "{rel}");
        assert_eq!(d.origin, full.origin, "{rel}");
        assert_eq!(d.fields, full.fields, "{rel}");
        assert_eq!(d.warnings, full.warnings, "{rel}");
        assert_eq!(d.files, full.files, "{rel}");
    }
}

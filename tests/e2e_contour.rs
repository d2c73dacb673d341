//! End to end: contour and shaded modes, band selection by tolerance, `fvr coeffs`.

mod common;
use common::*;

fn stderr_of(args: &[&str]) -> String {
    String::from_utf8_lossy(&run_ok(args).stderr).into_owned()
}

/// Frame `i` of the sequence written as `STEM.####.exr`: its image and header attributes.
fn frame(stem: &std::path::Path, i: usize) -> (fvr_exr::Image, Vec<(String, fvr_exr::AttrValue)>) {
    let p = format!("{}.{i:04}.exr", stem.display());
    fvr_exr::read_exr(std::path::Path::new(&p)).unwrap()
}

/// f_l0 of sin^16 θ (k = 8) for l = 0, 2, …, 8, and its energy F (ERRATA.md item 2).
const K8_COEFFS: [f64; 5] = [
    1.0618358752497,
    -0.9997209254764,
    0.6706331843682,
    -0.3504351207634,
    0.1402582622200,
];
const K8_ENERGY: f64 = 2.720966694255729;

/// (energy fraction, norm fraction) captured at degree L (even, ≤ 8) for k = 8.
fn k8_fractions(lmax: usize) -> (f64, f64) {
    let captured: f64 = K8_COEFFS[..=lmax / 2].iter().map(|c| c * c).sum();
    let e = captured / K8_ENERGY;
    (e, e.sqrt())
}

/// "97.31 % of the norm (94.70 % of the energy)" for k = 8 at degree L.
fn k8_capture_text(lmax: usize) -> String {
    let (e, n) = k8_fractions(lmax);
    format!(
        "{:.2} % of the norm ({:.2} % of the energy)",
        100.0 * n,
        100.0 * e
    )
}

#[test]
fn coeffs_prints_the_papers_numbers() {
    let out = run_ok(&["coeffs", "--k", "8", "--lmax", "4", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let close = |key: &str, want: f64, tol: f64| {
        let got = v[key].as_f64().unwrap();
        assert!((got - want).abs() < tol, "{key}: {got} vs {want}");
    };
    close("energy", 2.720966694, 1e-9);
    close("captured", 2.576686223, 1e-9);
    close("captured_fraction", 0.9470, 5e-5);
    // ‖f_4‖ / ‖f‖, the quantity --tolerance bounds: 97.31 %.
    close("captured_norm_fraction", k8_fractions(4).1, 1e-12);
    let (e, n) = (
        v["captured_fraction"].as_f64().unwrap(),
        v["captured_norm_fraction"].as_f64().unwrap(),
    );
    assert!((n - e.sqrt()).abs() < 1e-15 && n > e);
    assert_eq!(v["spectra"].as_u64(), Some(15));
    let f = &v["coefficients"];
    assert!((f[0]["f_l0"].as_f64().unwrap() - 1.0618358752497).abs() < 1e-12);
    assert!((f[2]["f_l0"].as_f64().unwrap() + 0.9997209254764).abs() < 1e-12);
    let text = String::from_utf8_lossy(&run_ok(&["coeffs", "--k", "8", "--lmax", "4"]).stdout)
        .into_owned();
    assert!(text.contains("94.70 %"), "{text}");
    assert!(text.contains("2.720966694"), "{text}");
    assert!(
        text.contains(&format!("{:.2} %", 100.0 * k8_fractions(4).1)),
        "{text}"
    );
}

/// The examples of issue 3: at k = 8, --tolerance 0.05 chooses L = 4 (15 spectra, 97.31 %
/// of the norm) and --tolerance 0.01 chooses L = 6 (28 spectra, 99.60 %), and the log says so.
/// An energy rule would choose L = 6 for 0.05 (L = 4 holds only 94.70 % of the energy).
#[test]
fn tolerance_chooses_the_degree_and_says_so() {
    let dir = scratch("e2e-tol");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "8"]);
    let out = dir.join("c.exr");
    let fvr_lmax = |path: &std::path::Path| {
        let (_, attrs) = fvr_exr::read_exr(path).unwrap();
        let get = |n: &str| attrs.iter().find(|(k, _)| k == n).map(|(_, v)| v.clone());
        assert_eq!(
            get("fvrMode"),
            Some(fvr_exr::AttrValue::Text("contour".into()))
        );
        assert_eq!(get("fvrK"), Some(fvr_exr::AttrValue::I32(8)));
        get("fvrLmax")
    };
    assert!(k8_fractions(4).0 < 0.95 && k8_fractions(4).1 >= 0.95);
    assert!(k8_fractions(4).1 < 0.99 && k8_fractions(6).1 >= 0.99);
    for (tol, lmax, spectra) in [("0.05", 4usize, 15), ("0.01", 6, 28)] {
        let e = stderr_of(&[
            "render",
            s(&vol),
            "-o",
            s(&out),
            "--size",
            "8",
            "--mode",
            "contour",
            "--k",
            "8",
            "--tolerance",
            tol,
        ]);
        let want = format!(
            "fvr: contour series to degree L = {lmax}: {spectra} spectra, capturing {} of \
             sin^16 θ (smallest L within --tolerance {tol})",
            k8_capture_text(lmax)
        );
        assert!(e.contains(&want), "want {want:?} in:\n{e}");
        assert_eq!(fvr_lmax(&out), Some(fvr_exr::AttrValue::I32(lmax as i32)));
    }
    // The default contour tolerance (0.1) keeps the paper's L = 4.
    let e = stderr_of(&[
        "render",
        s(&vol),
        "-o",
        s(&out),
        "--size",
        "8",
        "--mode",
        "contour",
    ]);
    assert!(
        e.contains("L = 4: 15 spectra") && e.contains("default --tolerance 0.1"),
        "{e}"
    );
    assert_eq!(fvr_lmax(&out), Some(fvr_exr::AttrValue::I32(4)));
    // `prepare` resolves the same arguments the same way, and logs it too.
    let store = dir.join("c.fvrs");
    let e = stderr_of(&[
        "prepare",
        s(&vol),
        "--modes",
        "contour",
        "--tolerance",
        "0.01",
        "-o",
        s(&store),
    ]);
    assert!(e.contains("L = 6: 28 spectra"), "{e}");
    // `coeffs` too.
    let o = run_ok(&["coeffs", "--k", "8", "--tolerance", "0.05", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["lmax"].as_u64(), Some(4));
    assert_eq!(v["spectra"].as_u64(), Some(15));
}

#[test]
fn contour_and_shaded_cli_agree_with_their_references_on_axis() {
    let dir = scratch("e2e-contour");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "gaussians", &["--size", "32", "--seed", "5"]);
    for mode in ["contour", "shaded"] {
        let f = dir.join(format!("{mode}-f.exr"));
        let r = dir.join(format!("{mode}-r.exr"));
        let mut common = vec!["--mode", mode, "--dir", "0,0,-1", "--size", "40", "-q"];
        // (Contours read no light: the flag would be refused.)
        if mode == "shaded" {
            common.extend(["--light", "0.3,0.4,0.866"]);
        }
        // On axis with pixels on voxel centres the trilinear march integrates exactly the
        // voxel sums, which the band-limited model's image also gives (the linear model's
        // image is those sums low-passed by sinc² per axis: 5e-2 away here).
        let mut a = vec![
            "render",
            s(&vol),
            "-o",
            s(&f),
            "--voxel-model",
            "band-limited",
        ];
        a.extend(&common);
        run_ok(&a);
        let mut b = vec!["reference", s(&vol), "-o", s(&r)];
        b.extend(&common);
        run_ok(&b);
        let (fi, _) = fvr_exr::read_exr(&f).unwrap();
        let (ri, _) = fvr_exr::read_exr(&r).unwrap();
        let want: Vec<f64> = ri.data.iter().map(|&v| v as f64).collect();
        let err = rel_l2(&fi.data, &want);
        assert!(err < 1e-4, "{mode}: {err}");
        assert!(want.iter().cloned().fold(0.0, f64::max) > 0.0);
    }
    // The exact (untruncated) reference differs from the truncated one by the truncation error.
    let t = dir.join("t.exr");
    let x = dir.join("x.exr");
    run_ok(&[
        "reference",
        s(&vol),
        "-o",
        s(&t),
        "--mode",
        "contour",
        "--dir",
        "1,1,1",
        "-q",
    ]);
    run_ok(&[
        "reference",
        s(&vol),
        "-o",
        s(&x),
        "--mode",
        "contour",
        "--dir",
        "1,1,1",
        "--exact",
        "-q",
    ]);
    let (ti, _) = fvr_exr::read_exr(&t).unwrap();
    let (xi, _) = fvr_exr::read_exr(&x).unwrap();
    let xw: Vec<f64> = xi.data.iter().map(|&v| v as f64).collect();
    let err = rel_l2(&ti.data, &xw);
    assert!(err > 1e-3 && err < 0.5, "truncation error {err}");
}

#[test]
fn bad_mode_parameters_fail_cleanly() {
    let dir = scratch("e2e-contour-bad");
    let vol = dir.join("g.nrrd");
    phantom(&vol, "sphere", &["--size", "8"]);
    let out = dir.join("o.exr");
    for (args, needle) in [
        (vec!["--mode", "contour", "--tolerance", "-1"], "tolerance"),
        (vec!["--mode", "xray", "--tolerance", "nan"], "tolerance"),
        (vec!["--mode", "shaded", "--lmax", "65"], "--lmax"),
        (
            vec!["--mode", "contour", "--k", "1000", "--tolerance", "0.001"],
            "above the supported 64",
        ),
        (vec!["--mode", "contour", "--k", "5000"], "--k"),
        (
            vec!["--mode", "contour", "--gradient", "gaussian:-2"],
            "gradient",
        ),
        (vec!["--mode", "shaded", "--light", "0,0,0"], "light"),
        (
            vec!["--mode", "contour", "--lmax", "4", "--tolerance", "0.1"],
            "cannot be used with",
        ),
    ] {
        let mut a = vec!["render", s(&vol), "-o", s(&out)];
        a.extend(args.iter());
        let o = run(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(needle) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
        assert!(!out.exists());
    }
}

/// A contour turntable prepares a store of the views' combined bands and says so; the frames
/// equal those of `--general-store`, which keeps every band. (24 frames: azimuthal orders up
/// to L = 8 are then distinct; 12 frames alias orders m and 12 − m and need fewer bands still.)
#[test]
fn a_turntable_gets_a_store_of_combined_bands() {
    let dir = scratch("e2e-turntable-store");
    let vol = dir.join("sl.nrrd");
    phantom(&vol, "shepp-logan", &["--size", "24"]);
    let render = |out: &str, extra: &[&str]| {
        let out = dir.join(out);
        let args = [
            &["render", s(&vol), "-o", s(&out), "--mode", "contour"][..],
            &[
                "--k",
                "8",
                "--lmax",
                "8",
                "--turntable",
                "24",
                "--elevation",
                "0",
            ],
            extra,
        ]
        .concat();
        (stderr_of(&args), dir.join(out.file_stem().unwrap()))
    };
    let (log, combined) = render("c.exr", &[]);
    assert!(log.contains("span 9 of the mode's 45 bands"), "{log}");
    assert!(log.contains("spectra of 9 band(s)"), "{log}");
    let (log, general) = render("g.exr", &["--general-store"]);
    assert!(!log.contains("combined bands serves"), "{log}");
    assert!(log.contains("spectra of 45 band(s)"), "{log}");
    for i in [0, 7, 23] {
        let ((a, _), (b, _)) = (frame(&combined, i), frame(&general, i));
        let err = fvr_testkit::rel_l2(&a.data, &b.data);
        assert!(err < 1e-5, "frame {i}: {err:e}");
    }
}

/// `fvr prepare --turntable` makes the store of the turntable's combined bands (into a file or
/// the cache, where `render` of the same turntable then reuses it): rendered from it, the
/// frames equal the general store's; a view off the turntable, X-ray or several modes are
/// refused; views whose weights have full rank prepare the general store and say so.
#[test]
fn prepare_shapes_a_store_by_its_views() {
    let dir = scratch("e2e-prepare-turntable");
    let vol = dir.join("sl.nrrd");
    phantom(&vol, "shepp-logan", &["--size", "20"]);
    let series = ["--k", "8", "--lmax", "8"];
    let turntable = ["--turntable", "24", "--elevation", "0"];
    let store = dir.join("t.fvrs");
    let log = stderr_of(
        &[
            &["prepare", s(&vol), "-o", s(&store), "--modes", "contour"][..],
            &series,
            &turntable,
        ]
        .concat(),
    );
    assert!(log.contains("span 9 of the mode's 45 bands"), "{log}");
    assert!(log.contains("prepared 9 band(s)"), "{log}");
    let info = String::from_utf8_lossy(&run_ok(&["info", s(&store)]).stdout).into_owned();
    assert!(
        info.contains("bands_summary: 9 combined of 45 SH (L = 8), for a set of views"),
        "{info}"
    );
    let render = |input: &std::path::Path, out: &str, extra: &[&str]| {
        let out = dir.join(out);
        let args = [
            &["render", s(input), "-o", s(&out), "--mode", "contour"][..],
            &series,
            &turntable,
            extra,
        ]
        .concat();
        (stderr_of(&args), dir.join(out.file_stem().unwrap()))
    };
    let (log, shaped) = render(&store, "c.exr", &[]);
    assert!(log.contains("spectra of 9 band(s)"), "{log}");
    let (log, general) = render(&vol, "g.exr", &["--general-store"]);
    assert!(log.contains("spectra of 45 band(s)"), "{log}");
    for i in [0, 5, 23] {
        let ((a, attrs), (b, general_attrs)) = (frame(&shaped, i), frame(&general, i));
        let err = fvr_testkit::rel_l2(&a.data, &b.data);
        assert!(err < 1e-5, "frame {i}: {err:e}");
        // The header says the store was shaped by views, and of how many bands.
        let combined = |attrs: &[(String, fvr_exr::AttrValue)]| {
            attrs
                .iter()
                .find(|(n, _)| n == "fvrCombinedBands")
                .map(|(_, v)| v.clone())
        };
        assert_eq!(
            combined(&attrs),
            Some(fvr_exr::AttrValue::V2I([9, 45])),
            "{attrs:?}"
        );
        assert_eq!(combined(&general_attrs), None);
    }
    // A view the turntable does not hold, from the shaped store: refused, naming the file.
    let out = dir.join("off.exr");
    let r = run(&[
        &["render", s(&store), "-o", s(&out), "--mode", "contour"][..],
        &series,
        &["--dir", "0,0,-1"],
    ]
    .concat());
    let err = stderr(&r);
    assert!(
        !r.status.success() && err.contains("not among them"),
        "{err}"
    );
    assert!(!out.exists());
    // Into the cache: a render of the same turntable reuses it.
    let cache = dir.join("cache");
    let in_cache = |args: &[&str]| {
        let o = fvr().env("FVR_CACHE", &cache).args(args).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        stderr(&o)
    };
    in_cache(
        &[
            &["prepare", s(&vol), "--modes", "contour"][..],
            &series,
            &turntable,
        ]
        .concat(),
    );
    let out = dir.join("r.exr");
    let log = in_cache(
        &[
            &["render", s(&vol), "-o", s(&out), "--mode", "contour"][..],
            &series,
            &turntable,
        ]
        .concat(),
    );
    assert!(log.contains("reusing the cached store"), "{log}");
    assert!(log.contains("spectra of 9 band(s)"), "{log}");
    // What views cannot shape is refused, and nothing is written.
    for (modes, why) in [
        ("xray", "an X-ray store has one band"),
        ("xray,contour", "not 2"),
    ] {
        let out = dir.join("refused.fvrs");
        let mut args = vec!["prepare", s(&vol), "-o", s(&out), "--modes", modes];
        if modes.contains("contour") {
            args.extend(series);
        }
        args.extend(turntable);
        let r = run(&args);
        let err = stderr(&r);
        assert!(!r.status.success() && err.contains(why), "{modes}: {err}");
        assert!(!out.exists());
    }
    // Directions of full rank keep every band.
    let views = dir.join("views.txt");
    let mut text = String::new();
    for i in 0..48 {
        let a = i as f64 * 2.399_963;
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / 48.0;
        let r = (1.0 - z * z).sqrt();
        text += &format!("{},{},{}\n", r * a.cos(), r * a.sin(), z);
    }
    std::fs::write(&views, text).unwrap();
    let out = dir.join("general.fvrs");
    let log = stderr_of(
        &[
            &["prepare", s(&vol), "-o", s(&out), "--modes", "contour"][..],
            &series,
            &["--views", s(&views)],
        ]
        .concat(),
    );
    assert!(log.contains("48 view(s) do not shape a store"), "{log}");
    assert!(log.contains("the general store serves them"), "{log}");
    assert!(log.contains("prepared 45 band(s)"), "{log}");
}

/// Shaded views with a fixed light all weigh the bands alike: `prepare --light` shapes a store
/// of one combined band for them, whose frames are the general store's. `--light` without a
/// view set is refused (the shaded bands do not depend on it).
#[test]
fn a_fixed_light_turntable_needs_one_band() {
    let dir = scratch("e2e-prepare-light");
    let vol = dir.join("sl.nrrd");
    phantom(&vol, "shepp-logan", &["--size", "20"]);
    let shading = ["--lmax", "2", "--light", "1,0.5,-0.3"];
    let turntable = ["--turntable", "12", "--elevation", "20"];
    let store = dir.join("lit.fvrs");
    let log = stderr_of(
        &[
            &["prepare", s(&vol), "-o", s(&store), "--modes", "shaded"][..],
            &shading,
            &turntable,
        ]
        .concat(),
    );
    assert!(log.contains("span 1 of the mode's"), "{log}");
    assert!(log.contains("prepared 1 band(s)"), "{log}");
    let render = |input: &std::path::Path, out: &str, extra: &[&str]| {
        let out = dir.join(out);
        let args = [
            &["render", s(input), "-o", s(&out), "--mode", "shaded"][..],
            &shading,
            &turntable,
            extra,
        ]
        .concat();
        run_ok(&args);
        dir.join(out.file_stem().unwrap())
    };
    let (shaped, general) = (
        render(&store, "a.exr", &[]),
        render(&vol, "b.exr", &["--general-store"]),
    );
    for i in [0, 4, 11] {
        let ((a, _), (b, _)) = (frame(&shaped, i), frame(&general, i));
        let err = fvr_testkit::rel_l2(&a.data, &b.data);
        assert!(
            err < 1e-5 && b.data.iter().any(|&v| v != 0.0),
            "frame {i}: {err:e}"
        );
    }
    let out = dir.join("refused.fvrs");
    let r = run(&[
        &["prepare", s(&vol), "-o", s(&out), "--modes", "shaded"][..],
        &shading,
    ]
    .concat());
    let err = stderr(&r);
    assert!(
        !r.status.success() && err.contains("--light shapes only"),
        "{err}"
    );
    assert!(!out.exists());
}

/// `fvr bench` reports the slab combine's achieved memory rate for a multi-band view (the
/// bytes it moved over its time), and none where no slab ran (one X-ray band).
#[test]
fn bench_reports_the_slab_combines_memory_rate() {
    let bench = |mode: &str| {
        let mut args = vec!["bench", "--phantom", "gaussians", "--phantom-size", "32"];
        args.extend(["--mode", mode, "--interp", "es:7", "--views", "2", "--json"]);
        // (X-ray reads no degree: --lmax would be refused.)
        if mode != "xray" {
            args.extend(["--lmax", "2"]);
        }
        let out = run_ok(&args);
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let j = bench("contour");
    let gbs = j["slab_combine_gbs"].as_f64().unwrap();
    assert!(gbs.is_finite() && gbs > 0.0, "{j}");
    assert!(j["slab_combine_ms"].as_f64().unwrap() > 0.0, "{j}");
    let j = bench("xray");
    assert!(j["slab_combine_gbs"].is_null(), "{j}");
}

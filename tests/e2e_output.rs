//! End to end: how a render names and previews its frames — sequences as compositing tools
//! read them (patterns, start frames, no stale frames mixed in), output extensions, and one
//! preview window for a whole turntable.

mod common;
use common::*;
use std::path::Path;

/// A small asymmetric volume (its turntable frames differ in brightness).
fn volume(dir: &Path) -> std::path::PathBuf {
    let vol = dir.join("g.nrrd");
    gaussians_nrrd(&vol, "20x24x18", 3);
    vol
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn render(vol: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["render", s(vol), "--no-cache", "-q", "--size", "24x24"];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn a_turntable_never_leaves_stale_frames_mixed_in() {
    let dir = scratch("e2e-seq-stale");
    let vol = volume(&dir);
    let out = dir.join("seq");
    std::fs::create_dir(&out).unwrap();
    let t = out.join("t.exr");
    let o = render(&vol, &["-o", s(&t), "--turntable", "8"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let old = std::fs::read(out.join("t.0002.exr")).unwrap();
    // Four frames into the folder of eight: refused before anything is written.
    let o = render(&vol, &["-o", s(&t), "--turntable", "4", "--axis", "0,1,0"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("4 frame(s)") && e.contains("t.0004.exr") && e.contains("--overwrite"),
        "{e}"
    );
    assert_eq!(names(&out).len(), 8);
    assert_eq!(
        std::fs::read(out.join("t.0002.exr")).unwrap(),
        old,
        "nothing rewritten"
    );
    // With --overwrite: exactly the new frames.
    let o = render(
        &vol,
        &[
            "-o",
            s(&t),
            "--turntable",
            "4",
            "--axis",
            "0,1,0",
            "--overwrite",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        names(&out),
        ["t.0000.exr", "t.0001.exr", "t.0002.exr", "t.0003.exr"]
    );
    assert_ne!(
        std::fs::read(out.join("t.0002.exr")).unwrap(),
        old,
        "the frame was rendered again"
    );
}

#[test]
fn patterns_and_start_frames_number_as_compositors_expect() {
    let dir = scratch("e2e-seq-pattern");
    let vol = volume(&dir);
    for (pattern, start, want) in [
        (
            "turn.####.exr",
            "1001",
            ["turn.1001.exr", "turn.1002.exr", "turn.1003.exr"],
        ),
        (
            "p_%06d.exr",
            "7",
            ["p_000007.exr", "p_000008.exr", "p_000009.exr"],
        ),
        ("q.exr", "0", ["q.0000.exr", "q.0001.exr", "q.0002.exr"]),
    ] {
        let out = dir.join(pattern.split(['.', '_']).next().unwrap());
        std::fs::create_dir(&out).unwrap();
        let o = render(
            &vol,
            &[
                "-o",
                s(&out.join(pattern)),
                "--turntable",
                "3",
                "--start-frame",
                start,
            ],
        );
        assert!(o.status.success(), "{pattern}: {}", stderr(&o));
        assert_eq!(names(&out), want, "{pattern}");
        // The header still counts the frames of the sequence from 0.
        let (_, attrs) = fvr_exr::read_exr(&out.join(want[2])).unwrap();
        let frame = attrs
            .iter()
            .find(|(n, _)| n == "fvrFrame")
            .map(|(_, v)| v.clone());
        assert_eq!(frame, Some(fvr_exr::AttrValue::I32(2)), "{pattern}");
    }
    // A single view to a pattern is numbered from the start frame.
    let one = dir.join("one");
    std::fs::create_dir(&one).unwrap();
    let o = render(
        &vol,
        &["-o", s(&one.join("v.####.exr")), "--start-frame", "12"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names(&one), ["v.0012.exr"]);
}

#[test]
fn an_output_named_for_another_format_is_refused() {
    let dir = scratch("e2e-seq-ext");
    let vol = volume(&dir);
    for (args, word) in [
        (vec!["-o", "e.png"], ".png"),
        (vec!["-o", "e.exr", "--png", "p.exr"], ".exr"),
        (vec!["-o", "noext"], "no extension"),
        (vec!["-o", "a.%s.exr"], "'%'"),
        (vec!["-o", "a.##.##.exr"], "two frame-number"),
    ] {
        let full: Vec<String> = args
            .iter()
            .map(|a| {
                if a.starts_with('-') {
                    a.to_string()
                } else {
                    dir.join(a).display().to_string()
                }
            })
            .collect();
        let refs: Vec<&str> = full.iter().map(String::as_str).collect();
        let o = render(&vol, &refs);
        assert!(!o.status.success(), "{args:?} accepted");
        let e = stderr(&o);
        assert!(e.contains(word), "{args:?}: {e}");
    }
    assert_eq!(names(&dir), ["g.nrrd"], "nothing written");
}

/// The `lo=… hi=…` of a preview's comment chunk.
fn window(png: &Path) -> String {
    let bytes = std::fs::read(png).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    let at = text.find("fvr preview: ").expect("a preview comment");
    let rest = &text[at..];
    // "fvr preview: lo=… hi=… how=…": the window, without how it was chosen.
    rest.split(' ')
        .skip(2)
        .take(2)
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn a_turntables_previews_share_one_window() {
    let dir = scratch("e2e-seq-preview");
    let vol = volume(&dir);
    let preview = |name: &str, extra: &[&str]| -> Vec<String> {
        let out = dir.join(name);
        std::fs::create_dir(&out).unwrap();
        let mut args = vec!["-o".to_string(), out.join("t.exr").display().to_string()];
        args.extend(["--png".into(), out.join("t.png").display().to_string()]);
        args.extend([
            "--turntable".into(),
            "4".into(),
            "--axis".into(),
            "1,0,0".into(),
        ]);
        args.extend(extra.iter().map(|a| a.to_string()));
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = render(&vol, &refs);
        assert!(o.status.success(), "{}", stderr(&o));
        (0..4)
            .map(|i| window(&out.join(format!("t.{i:04}.png"))))
            .collect()
    };
    let first = preview("first", &[]);
    assert!(
        first.iter().all(|w| w == &first[0]),
        "one window: {first:?}"
    );
    let own = preview("auto", &["--preview-window", "auto"]);
    assert_eq!(own[0], first[0], "the first frame sets the shared window");
    assert!(
        own.iter().any(|w| w != &own[0]),
        "frames differ in their own windows: {own:?}"
    );
    let fixed = preview(
        "fixed",
        &["--preview-window", "-1,5", "--preview-gamma", "1"],
    );
    assert!(fixed.iter().all(|w| w == "lo=-1 hi=5"), "{fixed:?}");
    let o = render(
        &vol,
        &["-o", s(&dir.join("x.exr")), "--preview-window", "5,1"],
    );
    assert!(!o.status.success() && stderr(&o).contains("LO must be below HI"));
}

/// `--mode xray,contour,shaded` writes one EXR whose layers `MODE.Y` are, within f32
/// rounding, the single-mode renders of the same store (a single mode reads only its band
/// group, formats/spectrum.md "Band groups", so its sums over bands group differently; so do
/// each mode's own spectra), with a coverage alpha, the standard camera and provenance; PyPI
/// OpenEXR reads the same. On the CT chest of ../shared when
/// present, else a phantom.
#[test]
fn three_modes_render_into_one_layered_exr() {
    let dir = scratch("e2e-layers");
    // Pixels large enough for the whole shadow to fit in the frame, with room around it.
    let (vol, pixel) = match shared_data() {
        Some(data) => (data.join("ctchest/CTChest4.nrrd"), "8"),
        None => (volume(&dir), "0.75"),
    };
    let size = "64x56";
    let view = [
        "--dir",
        "0.3,1,-0.2",
        "--up",
        "0,0,1",
        "--size",
        size,
        "--pixel",
        pixel,
    ];
    let store = dir.join("s.fvrs");
    let modes = "xray,contour,shaded";
    run_ok(&["prepare", s(&vol), "--modes", modes, "-o", s(&store), "-q"]);
    let layered = dir.join("l.exr");
    let mut args = vec!["render", s(&store), "-q", "-o", s(&layered)];
    args.extend_from_slice(&view);
    args.extend_from_slice(&["--mode", "xray,contour,shaded", "--alpha"]);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let back = fvr_exr::read_exr_frame(&layered).unwrap();
    let names: Vec<&str> = back.channels.iter().map(|c| c.0.as_str()).collect();
    assert_eq!(names, ["A", "contour.Y", "shaded.Y", "xray.Y"]);
    assert_eq!(back.display_size, [64, 56]);
    let text = |name: &str| match back.attrs.iter().find(|a| a.0 == name) {
        Some((_, fvr_exr::AttrValue::Text(t))) => t.clone(),
        other => panic!("{name}: {other:?}"),
    };
    assert_eq!(text("fvrMode"), "xray,contour,shaded");
    assert_eq!(text("fvrInput"), s(&store));
    assert_eq!(text("fvrStore"), s(&store));
    assert_eq!(text("fvrContentHash").len(), 64);
    for name in [
        "fvrContourK",
        "fvrContourLmax",
        "fvrShadedLight",
        "fvrShadedLmax",
    ] {
        assert!(back.attrs.iter().any(|a| a.0 == name), "{name}");
    }
    assert!(
        !back.attrs.iter().any(|a| a.0 == "fvrK"),
        "no unprefixed mode attribute"
    );
    // The camera maps the world origin to the display window's centre.
    let cam = back.camera.expect("worldToCamera and worldToNDC");
    let ndc = cam.world_to_ndc;
    assert!(
        (ndc[12] - 0.5).abs() < 1e-6 && (ndc[13] - 0.5).abs() < 1e-6,
        "{ndc:?}"
    );
    // Alpha: in [0, 1], full at the centre, empty in a corner of the default-fitting frame.
    let alpha = back.channel("A").unwrap();
    assert!(alpha.data.iter().all(|a| (0.0..=1.0).contains(a)));
    assert_eq!(alpha.get(32, 28), Some(1.0));
    let raws = dir.join("raw");
    std::fs::create_dir_all(&raws).unwrap();
    let mut expect = Vec::new();
    // The largest difference of `b` from `a`, and the peak |a|.
    let worst_of = |a: &[f32], b: &[f32]| {
        assert_eq!(a.len(), b.len());
        let peak = a.iter().fold(0f32, |m, v| m.max(v.abs()));
        let worst = a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
        (worst, peak)
    };
    for mode in ["xray", "contour", "shaded"] {
        let single = dir.join(format!("{mode}.exr"));
        let mut args = vec!["render", s(&store), "-q", "-o", s(&single)];
        args.extend_from_slice(&view);
        args.extend_from_slice(&["--mode", mode]);
        let o = run(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let (img, attrs) = fvr_exr::read_exr(&single).unwrap();
        let layer = back.channel(&format!("{mode}.Y")).unwrap();
        let (worst, peak) = worst_of(&img.data, &layer.data);
        assert!(
            worst <= 1e-6 * peak,
            "layer {mode} differs from the single-mode render by {worst} of {peak}"
        );
        // From the mode's own spectra (its bands only): the same within f32 rounding.
        let own = dir.join(format!("{mode}-own.exr"));
        let mut args = vec!["render", s(&vol), "--no-cache", "-q", "-o", s(&own)];
        args.extend_from_slice(&view);
        args.extend_from_slice(&["--mode", mode]);
        let o = run(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let (own, _) = fvr_exr::read_exr(&own).unwrap();
        let (worst, peak) = worst_of(&img.data, &own.data);
        assert!(worst <= 1e-5 * peak, "{mode}: {worst} of {peak}");
        assert!(img.data.iter().any(|v| *v != 0.0), "{mode} is not blank");
        let single_mode = attrs.iter().find(|a| a.0 == "fvrMode").unwrap();
        assert_eq!(single_mode.1, fvr_exr::AttrValue::Text(mode.into()));
        // What the other readers must find in the layer, bit for bit: the layer's pixels.
        let raw = raws.join(format!("{mode}.f32"));
        let bytes: Vec<u8> = layer.data.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(&raw, bytes).unwrap();
        expect.push(format!("{mode}.Y={}", raw.display()));
    }
    // A cropped data window holds the same pixels inside the shadow.
    let cropped = dir.join("c.exr");
    let mut args = vec!["render", s(&store), "-q", "-o", s(&cropped)];
    args.extend_from_slice(&view);
    args.extend_from_slice(&["--mode", "xray,contour,shaded", "--data-window", "shadow"]);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = fvr_exr::read_exr_frame(&cropped).unwrap();
    assert_eq!(c.display_size, [64, 56]);
    let (x0, y0) = (c.data_origin[0] as usize, c.data_origin[1] as usize);
    let xray = c.channel("xray.Y").unwrap();
    assert!(xray.width < 64 || xray.height < 56, "cropped to the shadow");
    let full = back.channel("xray.Y").unwrap();
    for y in 0..xray.height {
        for x in 0..xray.width {
            assert_eq!(xray.get(x, y), full.get(x + x0, y + y0));
        }
    }
    // Outside the data window the alpha is zero: nothing of the volume was cut.
    for y in 0..56 {
        for x in 0..64 {
            let inside = (x0..x0 + xray.width).contains(&x) && (y0..y0 + xray.height).contains(&y);
            if !inside {
                assert_eq!(alpha.get(x, y), Some(0.0), "({x}, {y})");
            }
        }
    }
    oiiotool_reads_the_layers(&dir, &layered, &expect);
    blender_reads_a_layer(&dir, &layered, &expect[1]);
    if !openexr_available() {
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/check_exr.py");
    let mut cmd = std::process::Command::new("python3");
    cmd.arg(&script).arg(&layered).args([
        "--width",
        "64",
        "--height",
        "56",
        "--channels",
        "A,contour.Y,shaded.Y,xray.Y",
        "--display-window",
        "0,0,64,56",
        "--attr",
        "fvrMode=xray,contour,shaded",
        "--attr",
        "fvrContourK:int=8",
    ]);
    for e in &expect {
        cmd.args(["--expect", e]);
    }
    let status = cmd.status().unwrap();
    assert!(
        status.success(),
        "check_exr.py rejected {}",
        layered.display()
    );
    let status = std::process::Command::new("python3")
        .arg(&script)
        .arg(&cropped)
        .args(["--width", &xray.width.to_string(), "--height"])
        .arg(xray.height.to_string())
        .args(["--channels", "contour.Y,shaded.Y,xray.Y", "--data-window"])
        .arg(format!("{x0},{y0},{},{}", xray.width, xray.height))
        .status()
        .unwrap();
    assert!(
        status.success(),
        "check_exr.py rejected {}",
        cropped.display()
    );
}

/// A mode given twice, and several modes where one is rendered, are refused.
#[test]
fn layered_modes_are_refused_where_they_cannot_be_honoured() {
    let dir = scratch("e2e-layers-bad");
    let vol = volume(&dir);
    let out = dir.join("x.exr");
    let o = render(&vol, &["-o", s(&out), "--mode", "xray,xray"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("given twice"), "{}", stderr(&o));
    let o = run(&[
        "reference",
        s(&vol),
        "-o",
        s(&out),
        "--mode",
        "xray,contour",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("one mode at a time"), "{}", stderr(&o));
    let o = render(
        &vol,
        &["-o", s(&out), "--mode", "contour", "--depth-cue", "1,0.1"],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("xray only"), "{}", stderr(&o));
    assert!(!out.exists());
}

/// OpenImageIO (`oiiotool`, what compositors' pipelines script) lists the layered file's three
/// layers, alpha and camera, and `--ch MODE.Y` extracts each layer bit for bit as the
/// single-mode render (`expect`: `MODE.Y=RAW` files of those renders). `tools/test.sh`
/// installs it and sets FVR_REQUIRE_OIIO=1, so there the check cannot be skipped.
fn oiiotool_reads_the_layers(dir: &Path, layered: &Path, expect: &[String]) {
    let required = std::env::var("FVR_REQUIRE_OIIO").as_deref() == Ok("1");
    let oiio = |args: &[&str]| std::process::Command::new("oiiotool").args(args).output();
    let Ok(info) = oiio(&["--info", "-v", s(layered)]) else {
        assert!(!required, "FVR_REQUIRE_OIIO=1 but oiiotool does not run");
        eprintln!("skipping the OpenImageIO check: oiiotool is not installed");
        return;
    };
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(info.status.success(), "{text}");
    assert!(
        text.contains("channel list: A, contour.Y, shaded.Y, xray.Y"),
        "{text}"
    );
    for attr in [
        "worldToCamera:",
        "worldToNDC:",
        "fvrMode: \"xray,contour,shaded\"",
    ] {
        assert!(text.contains(attr), "{attr}: {text}");
    }
    for e in expect {
        let (channel, raw) = e.split_once('=').unwrap();
        let out = dir.join(format!("oiio-{channel}.exr"));
        let o = oiio(&[s(layered), "--ch", channel, "--chnames", "Y", "-o", s(&out)]).unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (img, _) = fvr_exr::read_exr(&out).unwrap();
        let want = std::fs::read(raw).unwrap();
        let got: Vec<u8> = img.data.iter().flat_map(|v| v.to_le_bytes()).collect();
        assert!(
            got == want,
            "oiiotool --ch {channel} differs from the single-mode render"
        );
    }
}

/// Blender (3.4, the Debian package) opens the layered file as a multilayer image whose Image
/// node offers every layer as a pass, and its compositor passes the layer through bit for bit
/// (`tools/blender_layer.py`). Skipped where Blender is not installed (CI does not install it).
fn blender_reads_a_layer(dir: &Path, layered: &Path, expect: &str) {
    let (channel, raw) = expect.split_once('=').unwrap();
    let layer = channel.trim_end_matches(".Y");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/blender_layer.py");
    let out = dir.join(format!("blender-{layer}.exr"));
    let run = std::process::Command::new("blender")
        .args(["-b", "--factory-startup", "--python"])
        .arg(&script)
        .args(["--", s(layered), layer, s(&out)])
        .output();
    let Ok(o) = run else {
        eprintln!("skipping the Blender check: blender is not installed");
        return;
    };
    let log = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{log}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        log.contains("passes: Combined, Alpha, contour, shaded, xray"),
        "{log}"
    );
    let back = fvr_exr::read_exr_frame(&out).unwrap();
    let red = back.channel("R").expect("an RGB image");
    let got: Vec<u8> = red.data.iter().flat_map(|v| v.to_le_bytes()).collect();
    assert!(
        got == std::fs::read(raw).unwrap(),
        "Blender's {layer} pass differs"
    );
}

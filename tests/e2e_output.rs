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

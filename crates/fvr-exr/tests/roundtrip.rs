//! Writing and reading back OpenEXR files with `fvr_exr` itself.

mod common;

use common::{bits, Rng, TestDir};
use fvr_exr::{read_exr, write_exr, AttrValue, Compression, ExrError, Image};

const SIZES: [(usize, usize); 6] = [(1, 1), (3, 7), (7, 3), (1, 40), (40, 1), (257, 129)];

fn random_image(width: usize, height: usize, seed: u64) -> Image {
    let mut rng = Rng::new(seed);
    Image::from_fn(width, height, |_, _| rng.any_non_nan_f32())
}

fn attrs(list: &[(&str, AttrValue)]) -> Vec<(String, AttrValue)> {
    list.iter()
        .map(|(n, v)| (n.to_string(), v.clone()))
        .collect()
}

#[test]
fn lossless_compressions_are_bit_exact_for_any_non_nan_value() {
    let dir = TestDir::new("lossless");
    for (i, &(w, h)) in SIZES.iter().enumerate() {
        let image = random_image(w, h, i as u64 + 1);
        for c in Compression::ALL.into_iter().filter(|c| c.is_lossless()) {
            let path = dir.join(format!("{w}x{h}-{c}.exr"));
            write_exr(&path, &image, &[], c).unwrap();
            let (back, back_attrs) = read_exr(&path).unwrap();
            assert_eq!((back.width, back.height), (w, h), "{c} {w}x{h}");
            assert!(bits(&back.data) == bits(&image.data), "{c} {w}x{h}");
            assert!(back_attrs.is_empty(), "{c}: {back_attrs:?}");
        }
    }
}

#[test]
fn lossless_compressions_keep_nan_and_special_values() {
    let dir = TestDir::new("special");
    let specials = [
        f32::NAN,
        f32::from_bits(0x7fc0_1234),
        f32::from_bits(0xffa0_0001),
        f32::INFINITY,
        f32::NEG_INFINITY,
        -0.0,
        0.0,
        f32::MIN_POSITIVE,
        f32::from_bits(1),
        f32::MAX,
        f32::MIN,
    ];
    // Large enough that every method really compresses some blocks.
    let image = Image::from_fn(64, 64, |x, y| {
        if (x + y) % 5 == 0 {
            specials[(x * 7 + y) % specials.len()]
        } else {
            (x as f32 * 0.25).sin() * y as f32
        }
    });
    for c in Compression::ALL.into_iter().filter(|c| c.is_lossless()) {
        let path = dir.join(format!("{c}.exr"));
        write_exr(&path, &image, &[], c).unwrap();
        let (back, _) = read_exr(&path).unwrap();
        assert!(bits(&back.data) == bits(&image.data), "{c}");
    }
}

#[test]
fn row_zero_is_the_top_row() {
    let dir = TestDir::new("orientation");
    let image = Image::from_fn(3, 2, |x, y| (10 * y + x) as f32);
    let path = dir.join("o.exr");
    write_exr(&path, &image, &[], Compression::None).unwrap();
    let (back, _) = read_exr(&path).unwrap();
    assert_eq!(back.data, vec![0.0, 1.0, 2.0, 10.0, 11.0, 12.0]);
    assert_eq!(back.get(2, 1), Some(12.0));
}

#[test]
fn pxr24_is_within_its_documented_error() {
    let dir = TestDir::new("pxr24");
    let mut rng = Rng::new(99);
    // Finite values of every magnitude, plus both infinities.
    let image = Image::from_fn(257, 129, |x, y| match (x + 3 * y) % 97 {
        0 => f32::INFINITY,
        1 => f32::NEG_INFINITY,
        2 => f32::NAN,
        _ => loop {
            let v = rng.any_non_nan_f32();
            if v.is_finite() {
                break v;
            }
        },
    });
    let path = dir.join("p.exr");
    write_exr(&path, &image, &[], Compression::Pxr24).unwrap();
    let (back, _) = read_exr(&path).unwrap();
    let mut inexact = 0;
    for (&a, &b) in image.data.iter().zip(&back.data) {
        if a.is_nan() {
            assert!(b.is_nan());
            continue;
        }
        if a.is_infinite() {
            assert_eq!(a, b);
            continue;
        }
        let err = (f64::from(a) - f64::from(b)).abs();
        // Relative 2^-16 for normal numbers; 15 kept mantissa bits of a
        // subnormal are 2^-141 apart (rounding error <= 2^-142).
        let bound = (f64::from(a).abs() * 2f64.powi(-16)).max(2f64.powi(-142));
        assert!(err <= bound, "{a:e} -> {b:e}: error {err:e} > {bound:e}");
        assert_eq!(a.is_sign_negative(), b.is_sign_negative());
        inexact += usize::from(a.to_bits() != b.to_bits());
    }
    assert!(
        inexact > image.data.len() / 2,
        "PXR24 did not round at all?"
    );
}

#[test]
fn dwa_is_lossy_but_close_for_smooth_images() {
    let dir = TestDir::new("dwa");
    let image = Image::from_fn(200, 90, |x, y| {
        let (fx, fy) = (x as f32 / 200.0, y as f32 / 90.0);
        10.0 * (fx * 3.0).sin().abs() + 5.0 * fy + 0.5
    });
    let max = image.data.iter().copied().fold(0.0f32, f32::max);
    for c in [Compression::Dwaa, Compression::Dwab] {
        let path = dir.join(format!("{c}.exr"));
        write_exr(&path, &image, &[], c).unwrap();
        let (back, _) = read_exr(&path).unwrap();
        let worst = image
            .data
            .iter()
            .zip(&back.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 0.01 * max, "{c}: worst error {worst} of {max}");
        let size = std::fs::metadata(&path).unwrap().len();
        assert!(
            size < (image.data.len() * 4 / 2) as u64,
            "{c}: {size} bytes"
        );
    }
}

#[test]
fn attributes_round_trip() {
    let dir = TestDir::new("attrs");
    let given = attrs(&[
        ("fvrDir", AttrValue::V3F([0.0, -0.6, 0.8])),
        ("fvrMode", AttrValue::Text("mip".into())),
        ("fvrLatin1", AttrValue::Text("café ±µ ÿ ß Ø".into())),
        (
            "fvrUnicode",
            AttrValue::Text("θ = 30°, φ ∈ [0, 2π) 🙂".into()),
        ),
        ("fvrEmpty", AttrValue::Text(String::new())),
        ("fvrScale", AttrValue::F32(1.0e-7)),
        ("fvrNegZero", AttrValue::F32(-0.0)),
        ("fvrDouble", AttrValue::F64(std::f64::consts::PI)),
        ("fvrSeed", AttrValue::I32(i32::MIN)),
        ("fvrSize", AttrValue::V2I([256, -3])),
        ("fvrWindow", AttrValue::V2F([0.5, 1.5])),
        ("fvrDims", AttrValue::V3I([64, 64, 128])),
        (
            "fvrRot",
            AttrValue::M33F([0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
        ),
        (
            "fvrXform",
            AttrValue::M44F(std::array::from_fn(|i| i as f32 - 7.5)),
        ),
        ("a", AttrValue::I32(1)),
        ("A234567890123456789012345678901", AttrValue::I32(31)),
    ]);
    let image = Image::from_fn(5, 4, |x, y| (x * y) as f32);
    for c in [Compression::Zip, Compression::Piz, Compression::Pxr24] {
        let path = dir.join(format!("a-{c}.exr"));
        write_exr(&path, &image, &given, c).unwrap();
        let (_, back) = read_exr(&path).unwrap();
        let mut expected = given.clone();
        expected.sort_by(|a, b| a.0.cmp(&b.0));
        assert_eq!(back.len(), expected.len());
        for ((bn, bv), (en, ev)) in back.iter().zip(&expected) {
            assert_eq!(bn, en);
            // Compare floats by bits (-0.0).
            assert_eq!(format!("{bv:?}"), format!("{ev:?}"), "{bn}");
        }
        assert!(matches!(
            back.iter().find(|(n, _)| n == "fvrNegZero"),
            Some((_, AttrValue::F32(z))) if z.to_bits() == (-0.0f32).to_bits()
        ));
    }
}

#[test]
fn invalid_attributes_are_errors_and_write_nothing() {
    let dir = TestDir::new("badattrs");
    let path = dir.join("bad.exr");
    let image = Image::zeros(2, 2);
    let cases: Vec<(Vec<(String, AttrValue)>, &str)> = vec![
        (
            attrs(&[("fvrText", AttrValue::Text("nul\0byte".into()))]),
            "NUL",
        ),
        (
            attrs(&[("fvr.dir", AttrValue::I32(1))]),
            "only ASCII letters",
        ),
        (
            attrs(&[("fvr dir", AttrValue::I32(1))]),
            "only ASCII letters",
        ),
        (attrs(&[("θ", AttrValue::I32(1))]), "only ASCII letters"),
        (attrs(&[("", AttrValue::I32(1))]), "empty"),
        (attrs(&[("9lives", AttrValue::I32(1))]), "digit"),
        (attrs(&[("compression", AttrValue::I32(1))]), "standard"),
        (
            attrs(&[("software", AttrValue::Text("x".into()))]),
            "standard",
        ),
        (attrs(&[("dataWindow", AttrValue::V2I([1, 1]))]), "standard"),
        (
            attrs(&[("A2345678901234567890123456789012", AttrValue::I32(1))]),
            "at most 31",
        ),
        (
            attrs(&[("fvrX", AttrValue::I32(1)), ("fvrX", AttrValue::I32(2))]),
            "twice",
        ),
    ];
    for (list, needle) in cases {
        let err = write_exr(&path, &image, &list, Compression::Zip).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, ExrError::InvalidAttribute { .. }), "{msg}");
        assert!(msg.contains(needle), "{msg} lacks {needle}");
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        assert_eq!(err.path(), path.as_path());
        assert!(dir.listing().is_empty(), "{:?}", dir.listing());
    }
}

#[test]
fn invalid_images_are_errors_and_write_nothing() {
    let dir = TestDir::new("badimage");
    let path = dir.join("bad.exr");
    for image in [
        Image::zeros(0, 5),
        Image::zeros(5, 0),
        Image {
            width: 3,
            height: 3,
            data: vec![0.0; 8],
        },
    ] {
        let err = write_exr(&path, &image, &[], Compression::Zip).unwrap_err();
        assert!(matches!(err, ExrError::InvalidImage { .. }), "{err}");
        assert!(err.to_string().contains("bad.exr"), "{err}");
    }
    assert!(dir.listing().is_empty());
}

#[test]
fn missing_directory_is_an_error_naming_the_path() {
    let dir = TestDir::new("missingdir");
    let path = dir.join("no/such/dir/out.exr");
    let err = write_exr(&path, &Image::zeros(2, 2), &[], Compression::Zip).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ExrError::Io { .. }), "{msg}");
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    assert!(dir.listing().is_empty(), "{:?}", dir.listing());
}

#[test]
fn failed_rename_removes_the_temporary_file() {
    let dir = TestDir::new("rename");
    // The destination is a non-empty directory: everything succeeds up to
    // the rename, which fails.
    let path = dir.join("out.exr");
    std::fs::create_dir(&path).unwrap();
    std::fs::write(path.join("keep"), b"x").unwrap();
    let err = write_exr(&path, &Image::zeros(4, 4), &[], Compression::Zip).unwrap_err();
    assert!(matches!(err, ExrError::Io { .. }), "{err}");
    assert!(err.to_string().contains("rename"), "{err}");
    assert_eq!(dir.listing(), vec!["out.exr".to_string()]);
}

#[test]
fn overwrite_is_atomic_and_errors_keep_the_old_file() {
    let dir = TestDir::new("overwrite");
    let path = dir.join("out.exr");
    write_exr(&path, &Image::zeros(2, 2), &[], Compression::Zip).unwrap();
    let first = std::fs::read(&path).unwrap();

    let bad = Image {
        width: 2,
        height: 2,
        data: vec![1.0; 3],
    };
    assert!(write_exr(&path, &bad, &[], Compression::Zip).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), first);

    let ones = Image::from_fn(3, 1, |_, _| 1.0);
    write_exr(&path, &ones, &[], Compression::Rle).unwrap();
    assert_eq!(read_exr(&path).unwrap().0, ones);
    assert_eq!(dir.listing(), vec!["out.exr".to_string()]);
}

#[test]
fn read_errors_name_the_file() {
    let dir = TestDir::new("readerr");
    let missing = dir.join("missing.exr");
    let err = read_exr(&missing).unwrap_err();
    assert!(matches!(err, ExrError::Io { .. }), "{err}");
    assert!(
        err.to_string().starts_with(&missing.display().to_string()),
        "{err}"
    );

    let junk = dir.join("junk.exr");
    std::fs::write(&junk, b"this is not an OpenEXR file").unwrap();
    let err = read_exr(&junk).unwrap_err();
    assert!(matches!(err, ExrError::Exr { .. }), "{err}");
    assert!(
        err.to_string().starts_with(&junk.display().to_string()),
        "{err}"
    );
}

#[test]
fn files_from_other_writers() {
    use exr::prelude::{AnyChannel, AnyChannels, Encoding, FlatSamples, Layer, LayerAttributes};
    use exr::prelude::{AttributeValue, SmallVec, Text, WritableImage};

    let dir = TestDir::new("foreign");
    let write = |path: &std::path::Path, name: &str, samples: FlatSamples, text: &[u8]| {
        let mut list = SmallVec::new();
        list.push(AnyChannel::new(name, samples));
        let mut attributes = LayerAttributes::default();
        attributes.other.insert(
            Text::from("note"),
            AttributeValue::Text(Text::from_slice_unchecked(text)),
        );
        let layer = Layer::new(
            (2, 1),
            attributes,
            Encoding::SMALL_LOSSLESS,
            AnyChannels::sort(list),
        );
        exr::prelude::Image::from_layer(layer)
            .write()
            .to_file(path)
            .unwrap();
    };

    // A `half` Y channel and a Latin-1 text attribute.
    let half = dir.join("half.exr");
    let samples = vec![
        exr::prelude::f16::from_f32(0.5),
        exr::prelude::f16::from_f32(-2.0),
    ];
    write(&half, "Y", FlatSamples::F16(samples), b"caf\xe9");
    let (image, attrs) = read_exr(&half).unwrap();
    assert_eq!(image.data, vec![0.5, -2.0]);
    assert_eq!(
        attrs,
        vec![("note".to_string(), AttrValue::Text("café".into()))]
    );

    // No Y channel.
    let rgb = dir.join("r.exr");
    write(&rgb, "R", FlatSamples::F32(vec![1.0, 2.0]), b"x");
    let err = read_exr(&rgb).unwrap_err();
    assert!(matches!(err, ExrError::MissingChannel { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("r.exr") && msg.contains("channels in the file: R"),
        "{msg}"
    );
}

#[test]
fn output_is_byte_identical_for_identical_input() {
    // The `exr` crate keeps attributes in a `HashMap` (a different order on
    // every write); `write_exr` sorts them, so files are reproducible.
    let dir = TestDir::new("deterministic");
    let image = random_image(300, 200, 5);
    let many: Vec<(String, AttrValue)> = (0..12)
        .map(|i| (format!("fvrA{i}"), AttrValue::I32(i)))
        .chain([("fvrMode".to_string(), AttrValue::Text("mip".into()))])
        .collect();
    let mut reversed = many.clone();
    reversed.reverse();
    for c in Compression::ALL {
        let (a, b) = (dir.join("a.exr"), dir.join("b.exr"));
        write_exr(&a, &image, &many, c).unwrap();
        write_exr(&b, &image, &reversed, c).unwrap();
        assert!(
            std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
            "{c}"
        );
        assert_eq!(read_exr(&a).unwrap().1.len(), many.len());
    }
}

/// Layers, alpha, a data window and the camera survive a write and a read; the cropped
/// channels are the images' pixels inside the window, the display window is the whole image.
#[test]
fn layered_frames_keep_layers_alpha_window_and_camera() {
    use fvr_exr::{read_exr_frame, write_exr_frame, CameraMatrices, ExrFrame, PixelRect};
    let dir = TestDir::new("layered");
    let (w, h) = (37, 21);
    let a = random_image(w, h, 11);
    let b = random_image(w, h, 12);
    let alpha = Image::from_fn(w, h, |x, y| ((x + y) % 3) as f32 / 2.0);
    let camera = CameraMatrices {
        world_to_camera: std::array::from_fn(|i| i as f32 - 3.5),
        world_to_ndc: std::array::from_fn(|i| 0.25 * i as f32),
    };
    let rect = PixelRect {
        x: 5,
        y: 3,
        width: 20,
        height: 11,
    };
    let extra = attrs(&[("fvrMode", AttrValue::Text("xray,contour".into()))]);
    for window in [None, Some(rect)] {
        let path = dir.join(format!("layers-{}.exr", window.is_some()));
        let frame = ExrFrame {
            layers: &[("xray", &a), ("contour", &b)],
            alpha: Some(&alpha),
            data_window: window,
            camera: Some(camera),
            attrs: &extra,
        };
        write_exr_frame(&path, &frame, Compression::Zip).unwrap();
        let back = read_exr_frame(&path).unwrap();
        assert_eq!(back.display_size, [w, h]);
        let r = window.unwrap_or(PixelRect {
            x: 0,
            y: 0,
            width: w,
            height: h,
        });
        assert_eq!(back.data_origin, [r.x as i64, r.y as i64]);
        let names: Vec<&str> = back.channels.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(names, ["A", "contour.Y", "xray.Y"]);
        for (name, full) in [("xray.Y", &a), ("contour.Y", &b), ("A", &alpha)] {
            let got = back.channel(name).unwrap();
            assert_eq!((got.width, got.height), (r.width, r.height), "{name}");
            for y in 0..r.height {
                for x in 0..r.width {
                    let want = full.get(x + r.x, y + r.y).unwrap();
                    assert_eq!(got.get(x, y).unwrap().to_bits(), want.to_bits(), "{name}");
                }
            }
        }
        assert_eq!(back.camera, Some(camera));
        assert_eq!(back.attrs, extra);
        // A layered file has no plain Y: read_exr names the channels it found.
        let err = read_exr(&path).unwrap_err().to_string();
        assert!(err.contains("xray.Y"), "{err}");
    }
}

/// Bad layers and windows are refused before any file is created.
#[test]
fn layered_frames_refuse_bad_layers_and_windows() {
    use fvr_exr::{write_exr_frame, ExrFrame, PixelRect};
    let dir = TestDir::new("layered-bad");
    let a = Image::zeros(8, 6);
    let small = Image::zeros(7, 6);
    let rect = |x, y, width, height| PixelRect {
        x,
        y,
        width,
        height,
    };
    type Case<'a> = (
        &'a str,
        Vec<(&'a str, &'a Image)>,
        Option<PixelRect>,
        &'a str,
    );
    let cases: Vec<Case> = vec![
        ("none", vec![], None, "no image"),
        ("sizes", vec![("a", &a), ("b", &small)], None, "same size"),
        ("twice", vec![("a", &a), ("a", &a)], None, "twice"),
        ("unnamed", vec![("", &a), ("b", &a)], None, "layer name"),
        ("dot", vec![("a.b", &a)], None, "contains '.'"),
        ("digit", vec![("1a", &a)], None, "starts with a digit"),
        (
            "outside",
            vec![("a", &a)],
            Some(rect(4, 0, 5, 6)),
            "not inside",
        ),
        (
            "empty",
            vec![("a", &a)],
            Some(rect(0, 0, 0, 6)),
            "not inside",
        ),
    ];
    for (name, layers, window, why) in cases {
        let path = dir.join(format!("{name}.exr"));
        let frame = ExrFrame {
            layers: &layers,
            alpha: None,
            data_window: window,
            camera: None,
            attrs: &[],
        };
        let err = write_exr_frame(&path, &frame, Compression::Zip).unwrap_err();
        assert!(
            matches!(err, ExrError::InvalidImage { .. }),
            "{name}: {err}"
        );
        assert!(err.to_string().contains(why), "{name}: {err}");
        assert!(!path.exists(), "{name}");
    }
}

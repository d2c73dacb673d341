//! The 16-bit PNG preview, decoded with the `png` crate.

mod common;

use std::path::Path;

use common::TestDir;
use fvr_exr::{tone_map, write_png_preview, ExrError, Image, PreviewOptions};

struct Decoded {
    width: u32,
    height: u32,
    values: Vec<u16>,
    gamma: Option<f32>,
    comment: Option<String>,
}

fn decode(path: &Path) -> Decoded {
    let mut decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut buf).unwrap();
    assert_eq!(frame.color_type, png::ColorType::Grayscale);
    assert_eq!(frame.bit_depth, png::BitDepth::Sixteen);
    let values = buf[..frame.buffer_size()]
        .chunks_exact(2)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect();
    let info = reader.info();
    Decoded {
        width: frame.width,
        height: frame.height,
        values,
        gamma: info.source_gamma.map(|g| g.into_value()),
        comment: info
            .uncompressed_latin1_text
            .iter()
            .find(|t| t.keyword == "Comment")
            .map(|t| t.text.clone()),
    }
}

const LINEAR_MAX: PreviewOptions = PreviewOptions {
    percentile: 100.0,
    gamma: 1.0,
};

#[test]
fn linear_ramp_decodes_to_exact_values() {
    let dir = TestDir::new("png-ramp");
    let path = dir.join("ramp.png");
    // 256 columns 0..=255, two rows (the second one doubled and clamped).
    let image = Image::from_fn(256, 2, |x, y| (x * (y + 1)) as f32);
    write_png_preview(&path, &image, &LINEAR_MAX).unwrap();
    let d = decode(&path);
    assert_eq!((d.width, d.height), (256, 2));
    // lo = 0, hi = max = 510: pixel v -> round(v / 510 * 65535).
    let expected: Vec<u16> = image
        .data
        .iter()
        .map(|&v| (f64::from(v) / 510.0 * 65535.0).round() as u16)
        .collect();
    assert_eq!(d.values, expected);
    assert_eq!(d.values[255], 32768); // 255/510 -> half way, top row first
    assert_eq!(d.values[256 + 255], 65535);
    assert_eq!(d.gamma, Some(1.0));
    let comment = d.comment.unwrap();
    assert!(comment.contains("lo=0 hi=510"), "{comment}");
    assert_eq!(dir.listing(), vec!["ramp.png".to_string()]);
}

#[test]
fn ramp_with_exact_257_steps() {
    let dir = TestDir::new("png-257");
    let path = dir.join("r.png");
    let image = Image::from_fn(1, 256, |_, y| y as f32);
    write_png_preview(&path, &image, &LINEAR_MAX).unwrap();
    let d = decode(&path);
    assert_eq!(d.values, (0..256u16).map(|v| v * 257).collect::<Vec<_>>());
}

#[test]
fn default_options_use_gamma_and_robust_max() {
    let dir = TestDir::new("png-default");
    let path = dir.join("d.png");
    // 1000 pixels 0..1 plus one hot pixel: the 99.9th percentile ignores it.
    let mut data: Vec<f32> = (0..1000).map(|i| i as f32 / 999.0).collect();
    data.push(1.0e9);
    let image = Image {
        width: data.len(),
        height: 1,
        data,
    };
    let options = PreviewOptions::default();
    assert_eq!(options.percentile, 99.9);
    assert!((options.gamma - 1.0 / 2.2).abs() < 1e-12);
    write_png_preview(&path, &image, &options).unwrap();
    let d = decode(&path);
    let (map, values) = tone_map(&image, &options);
    assert_eq!((map.lo, map.hi), (0.0, 1.0));
    assert_eq!(d.values, values);
    for (i, &v) in d.values.iter().take(1000).enumerate() {
        let t = i as f64 / 999.0;
        let want = (t.powf(1.0 / 2.2) * 65535.0).round() as u16;
        assert!(v.abs_diff(want) <= 1, "{i}: {v} vs {want}");
    }
    assert_eq!(d.values[1000], 65535);
    assert!((d.gamma.unwrap() - 1.0 / 2.2).abs() < 1e-5);
}

#[test]
fn constant_and_non_finite_images_are_black() {
    let dir = TestDir::new("png-const");
    for (i, data) in [
        vec![7.0f32; 12],
        vec![0.0; 12],
        vec![f32::NAN; 12],
        [f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 3.0].repeat(3),
    ]
    .into_iter()
    .enumerate()
    {
        let path = dir.join(format!("c{i}.png"));
        let image = Image {
            width: 4,
            height: 3,
            data,
        };
        write_png_preview(&path, &image, &PreviewOptions::default()).unwrap();
        let d = decode(&path);
        assert!(d.values.iter().all(|&v| v == 0), "{i}: {:?}", d.values);
        assert!(d.comment.unwrap().contains("constant"));
    }
}

#[test]
fn errors_name_the_file_and_leave_nothing() {
    let dir = TestDir::new("png-errors");
    let missing = dir.join("missing/p.png");
    let err =
        write_png_preview(&missing, &Image::zeros(2, 2), &PreviewOptions::default()).unwrap_err();
    assert!(matches!(err, ExrError::Io { .. }), "{err}");
    assert!(
        err.to_string().contains(&missing.display().to_string()),
        "{err}"
    );

    let path = dir.join("p.png");
    let bad = PreviewOptions {
        percentile: 0.0,
        gamma: 1.0,
    };
    let err = write_png_preview(&path, &Image::zeros(2, 2), &bad).unwrap_err();
    assert!(matches!(err, ExrError::InvalidOptions { .. }), "{err}");
    assert!(err.to_string().contains("p.png"), "{err}");

    let err =
        write_png_preview(&path, &Image::zeros(0, 2), &PreviewOptions::default()).unwrap_err();
    assert!(matches!(err, ExrError::InvalidImage { .. }), "{err}");
    assert!(dir.listing().is_empty(), "{:?}", dir.listing());
}

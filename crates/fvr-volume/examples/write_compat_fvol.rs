//! Writes the compatibility store `tests/data/tiny-v1.fvol` (run once per format version:
//! `cargo run -p fvr-volume --example write_compat_fvol -- crates/fvr-volume/tests/data/tiny-v1.fvol`).
fn main() {
    let vol = fvr_volume::Volume::from_fn([3, 4, 5], [0.5, 1.0, 2.5], |i, j, k| {
        (i as f32) - 2.0 * (j as f32) + 0.25 * (k as f32 * k as f32)
    })
    .unwrap();
    let info = fvr_volume::fvol::StoreInfo {
        frame_declared: true,
        original_type: Some(fvr_volume::ScalarType::I16),
        original_range: Some([-6.0, 8.0]),
        centre_lps: [1.5, -2.0, 30.0],
        metadata: vec![
            ("reader".into(), "nrrd".into()),
            ("source".into(), "tiny.nrrd".into()),
            ("operation".into(), "none".into()),
        ],
    };
    let p = std::path::Path::new(&std::env::args().nth(1).unwrap()).to_path_buf();
    let h = fvr_volume::fvol::write(&p, &vol, &info).unwrap();
    println!("{}", h.hash_hex());
}

#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some(path) = fvr_fuzz::input_file(data, "fvol") else {
        return;
    };
    let _ = fvr_volume::fvol::read(&path);
    if let Ok(reader) = fvr_volume::fvol::FvolReader::open(&path) {
        let [nx, ny, nz] = reader.header().dims;
        if nz > 0 {
            // One plane, bounded like the input itself so a header cannot force a huge buffer.
            if let Some(n) = nx.checked_mul(ny).filter(|&n| n <= fvr_fuzz::MAX_INPUT) {
                let mut plane = vec![0.0f32; n];
                let _ = reader.read_planes(0..1, &mut plane);
            }
        }
    }
});

#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Some(path) = fvr_fuzz::input_file(data, "nrrd") {
        let _ = fvr_volume::nrrd::read(&path);
        // The streaming path of `fvr info`.
        let _ = fvr_volume::describe(&path, &fvr_volume::OpenOptions::default());
    }
});

#![no_main]
use libfuzzer_sys::fuzz_target;

// Series assembly: the input is up to 8 slices (see `fvr_fuzz::input_dir`), read as a folder.
fuzz_target!(|data: &[u8]| {
    if let Some(dir) = fvr_fuzz::input_dir(data) {
        let _ = fvr_volume::dicom::read_dir(&dir, None);
    }
});

#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some(path) = fvr_fuzz::input_file(data, "fvrs") else {
        return;
    };
    let _ = fvr_store::read_manifest(&path);
    if let Ok(store) = fvr_store::SpectrumStore::open(&path) {
        let _ = store.verify();
    }
});

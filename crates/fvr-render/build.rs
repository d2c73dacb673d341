//! Sets `cfg(fvr_avx512)` when the compiler has the AVX-512 intrinsics (stable since Rust
//! 1.89; the workspace's minimum is 1.85), for the AVX-512 loop of `src/peak.rs`.
use std::process::Command;

fn main() {
    println!("cargo:rustc-check-cfg=cfg(fvr_avx512)");
    println!("cargo:rerun-if-env-changed=RUSTC");
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let minor = Command::new(rustc)
        .arg("--version")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|v| {
            // "rustc 1.95.0 (…)"
            let version = v.split_whitespace().nth(1)?.to_string();
            let mut parts = version.split('.');
            let major: u32 = parts.next()?.parse().ok()?;
            let minor: u32 = parts.next()?.parse().ok()?;
            Some((major, minor))
        });
    if matches!(minor, Some((1, m)) if m >= 89) || matches!(minor, Some((major, _)) if major > 1) {
        println!("cargo:rustc-cfg=fvr_avx512");
    }
}

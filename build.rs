//! Build script: sets `evstream_avx512` when the compiler is Rust 1.89 or newer (where the
//! AVX-512 target feature and intrinsics are stable), so the AVX-512 builds of the dense
//! kernels (`estimate::ekf::dense`) compile there and the crate still builds with its MSRV
//! (1.85) without them. Nothing else: no dependency, no generated code.

use std::process::Command;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let minor = Command::new(rustc)
        .arg("--version")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        // "rustc 1.95.0 (…)": the minor version.
        .and_then(|v| {
            v.split_whitespace()
                .nth(1)?
                .split('.')
                .nth(1)?
                .parse::<u32>()
                .ok()
        });
    if minor.is_some_and(|m| m >= 89) {
        println!("cargo::rustc-cfg=evstream_avx512");
    }
}

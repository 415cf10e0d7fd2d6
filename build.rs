//! Build script: decides whether the GPU tests run. With a Vulkan driver installed (an ICD
//! manifest, `*.json`, in a standard folder, or `VK_ICD_FILENAMES` / `VK_DRIVER_FILES` set) or
//! with `CULTURESIM_REQUIRE_GPU` set, it turns on `cfg(gpu_tests)`: the GPU tests then run and a
//! GPU engine that fails to open fails them. Without either, the test runner reports them
//! ignored, saying why, instead of passing them silently.

use std::path::Path;

/// Where the Vulkan loader looks for driver manifests on Linux.
const ICD_DIRS: [&str; 3] = [
    "/usr/share/vulkan/icd.d",
    "/etc/vulkan/icd.d",
    "/usr/local/share/vulkan/icd.d",
];

/// Variables that name drivers directly, or promise one.
const ENV: [&str; 3] = [
    "VK_ICD_FILENAMES",
    "VK_DRIVER_FILES",
    "CULTURESIM_REQUIRE_GPU",
];

fn has_manifest(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries
            .flatten()
            .any(|e| e.path().extension().is_some_and(|x| x == "json"))
    })
}

fn main() {
    println!("cargo::rustc-check-cfg=cfg(gpu_tests)");
    println!("cargo::rerun-if-changed=build.rs");
    for var in ENV {
        println!("cargo::rerun-if-env-changed={var}");
    }
    let mut found = ENV
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()));
    for dir in ICD_DIRS {
        let dir = Path::new(dir);
        // Only folders that exist: Cargo reruns a script every build for a missing path.
        if dir.is_dir() {
            println!("cargo::rerun-if-changed={}", dir.display());
            found |= has_manifest(dir);
        }
    }
    if found {
        println!("cargo::rustc-cfg=gpu_tests");
    }
}

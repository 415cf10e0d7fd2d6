//! Build script: decides whether the GPU and Slurm tests run. With a Vulkan driver installed (an
//! ICD manifest, `*.json`, in a standard folder, or `VK_ICD_FILENAMES` / `VK_DRIVER_FILES` set)
//! or with `CULTURESIM_REQUIRE_GPU` set, it turns on `cfg(gpu_tests)`: the GPU tests then run
//! and a GPU engine that fails to open fails them. With Slurm's `sinfo` on the `PATH` or
//! `CULTURESIM_REQUIRE_SLURM` set, `cfg(slurm_tests)`: the Slurm sweep test runs, and a cluster
//! that does not answer fails it. Without them, the test runner reports the tests ignored,
//! saying why, instead of passing them silently.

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

/// `name` is an executable file in a folder of `PATH`.
fn on_path(name: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|path| {
        std::env::split_paths(&path).any(|dir| {
            std::fs::metadata(dir.join(name)).is_ok_and(|m| {
                use std::os::unix::fs::PermissionsExt;
                m.is_file() && m.permissions().mode() & 0o111 != 0
            })
        })
    })
}

fn main() {
    println!("cargo::rustc-check-cfg=cfg(gpu_tests)");
    println!("cargo::rustc-check-cfg=cfg(slurm_tests)");
    println!("cargo::rerun-if-env-changed=CULTURESIM_REQUIRE_SLURM");
    println!("cargo::rerun-if-env-changed=PATH");
    if on_path("sinfo")
        || std::env::var_os("CULTURESIM_REQUIRE_SLURM").is_some_and(|x| !x.is_empty())
    {
        println!("cargo::rustc-cfg=slurm_tests");
    }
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

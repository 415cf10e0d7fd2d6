//! Helpers shared by the test modules.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use culturesim::culture::{self, Built};
use culturesim::scene::{LoadedScene, Scene, parse_scene_text};

/// The repository root (scenes live under it).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The paper's uniformly plated culture and run (`scenes/paper_uniform.toml`): the culture the
/// plating, growth, engine and golden-hash tests are pinned on (the shipped scenes' aggregated
/// layout has its own tests, in `dynamics` and `backend`).
pub fn uniform_scene_path() -> PathBuf {
    root().join("scenes/paper_uniform.toml")
}

/// The paper's uniform scene with overrides, as the CLI would load it.
pub fn scene_with(sets: &[&str]) -> Scene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let path = uniform_scene_path();
    let text = std::fs::read_to_string(&path).expect("the uniform scene");
    parse_scene_text(&text, &path.display().to_string(), &sets, None).expect("valid scene")
}

pub fn build(scene: Scene) -> Built {
    culture::build(&LoadedScene::from_scene(scene)).expect("culture builds")
}

/// Run the binary.
pub fn culturesim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_culturesim"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run culturesim")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Exit code, panicking with the output when the process was killed (a panic is a failure).
pub fn code(o: &Output) -> i32 {
    o.status
        .code()
        .unwrap_or_else(|| panic!("killed by a signal: {}", stderr(o)))
}

/// Assert a command failed as bad input (exit 2, no panic) and its message contains `needle`.
pub fn assert_bad_input(o: &Output, needle: &str) {
    let err = stderr(o);
    assert_eq!(code(o), 2, "expected exit 2, stderr: {err}");
    assert!(!err.contains("panicked"), "panicked: {err}");
    assert!(err.contains(needle), "stderr lacks {needle:?}: {err}");
}

pub fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A successful command's stdout as JSON (exit 0 asserted, stderr shown otherwise).
pub fn json_of(o: &Output) -> serde_json::Value {
    assert_eq!(code(o), 0, "{}", stderr(o));
    serde_json::from_str(&stdout(o)).expect("JSON on stdout")
}

/// Start the binary with `args`, wait until `file` is being written (the command is in its
/// loop), let it run `more` longer, then send SIGINT as Ctrl-C would; its output.
pub fn interrupt_once_writing(args: &[&str], file: &Path, more: std::time::Duration) -> Output {
    interrupt_when(
        args,
        &|_| std::fs::metadata(file).is_ok_and(|m| m.len() > 0),
        more,
    )
}

/// As [`interrupt_once_writing`], waiting until the run's LVM spool — a file without a name,
/// seen among the process's open files as `… (deleted)` — holds data.
pub fn interrupt_once_spooling(args: &[&str], more: std::time::Duration) -> Output {
    interrupt_when(args, &spooling, more)
}

/// Whether process `pid` has a nameless (deleted) file open that holds data.
pub fn spooling(pid: u32) -> bool {
    let Ok(fds) = std::fs::read_dir(format!("/proc/{pid}/fd")) else {
        return false;
    };
    fds.flatten().any(|fd| {
        std::fs::read_link(fd.path()).is_ok_and(|t| t.to_string_lossy().ends_with(" (deleted)"))
            && std::fs::metadata(fd.path()).is_ok_and(|m| m.len() > 0)
    })
}

fn interrupt_when(args: &[&str], ready: &dyn Fn(u32) -> bool, more: std::time::Duration) -> Output {
    use std::process::Stdio;
    let child = Command::new(env!("CARGO_BIN_EXE_culturesim"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start culturesim");
    for _ in 0..600 {
        if ready(child.id()) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(more);
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(killed.success());
    child.wait_with_output().expect("wait for culturesim")
}

//! `culturesim sweep`: the same 2×2 grid gives the same `results.csv` locally and as a Slurm
//! array job (each point's `point.json` carries the `SLURM_ARRAY_TASK_ID` it ran under); a
//! restarted sweep runs no finished point again; a bad value fails its point alone (exit 1); a
//! bad sweep file is refused naming the key and the line (exit 2) before anything runs; a sweep
//! killed mid-way resumes to the same table. Runs are 2–6 s of the paper culture on the CPU.
//!
//! The Slurm test needs a cluster answering `sinfo` (`scripts/slurm-local.sh` starts one on this
//! machine). The build script turns it on (`cfg(slurm_tests)`) where `sinfo` is installed or
//! `CULTURESIM_REQUIRE_SLURM` is set (CI): it then fails if no cluster answers. Elsewhere the
//! test runner reports it ignored, with the reason.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common::{code, culturesim, path_str, stderr, uniform_scene_path};

/// A sweep file in `dir` with `out = "out"`, the paper scene, a CPU engine and short runs.
fn sweep_file(dir: &Path, duration_s: f64, points: &str) -> PathBuf {
    let text = format!(
        "scene = {scene:?}\nout = \"out\"\n\
         columns = [\"final_total_motion\", \"spikes_total\", \"mean_rate_hz\", \"seed\"]\n\
         [set]\n\"run.duration_s\" = {duration_s:?}\n\"run.engine\" = \"cpu\"\n{points}",
        scene = path_str(&uniform_scene_path()),
    );
    let path = dir.join("sweep.toml");
    std::fs::write(&path, text).expect("write sweep file");
    path
}

const GRID_2X2: &str = "[grid]\n\"stimulus.amplitude_mv\" = [20, 40.0]\n\"run.seed\" = [1, 2]\n";

fn sweep(file: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["sweep", path_str(file)];
    args.extend_from_slice(extra);
    culturesim(&args)
}

fn table(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("out/results.csv")).expect("results.csv")
}

fn point_json(dir: &Path, k: usize) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join(format!("out/points/{k}/point.json")))
        .expect("point.json");
    serde_json::from_str(&text).expect("point.json is JSON")
}

/// A cluster that answers `sinfo` with a usable node: the Slurm tests run only where `sinfo`
/// is installed (or `CULTURESIM_REQUIRE_SLURM` is set), so a cluster that does not answer
/// there fails them, saying how to start one.
fn assert_slurm_up() {
    let up = Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .output()
        .map(|o| {
            let s = String::from_utf8_lossy(&o.stdout);
            o.status.success() && s.lines().any(|l| l.contains("idle") || l.contains("mix"))
        })
        .unwrap_or(false);
    assert!(
        up,
        "Slurm is installed (or CULTURESIM_REQUIRE_SLURM is set) but no cluster answers \
         `sinfo` with an idle node: start one with scripts/slurm-local.sh"
    );
}

/// The 2×2 grid's table, run here.
fn local_table() -> String {
    let local = tempfile::tempdir().unwrap();
    let file = sweep_file(local.path(), 6.0, GRID_2X2);
    let out = sweep(&file, &["--jobs", "2"]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    table(local.path())
}

#[test]
fn a_grid_gives_one_row_per_point_in_order() {
    let expected = local_table();
    let lines: Vec<&str> = expected.lines().collect();
    assert_eq!(
        lines[0],
        "point,stimulus.amplitude_mv,run.seed,status,error,final_total_motion,spikes_total,\
         mean_rate_hz,seed"
    );
    assert_eq!(lines.len(), 5, "{expected}");
    assert!(lines[2].starts_with("1,20,2,ok,,"), "{expected}");
    assert!(lines[3].starts_with("2,40.0,1,ok,,"), "{expected}");
    assert!(!expected.contains("failed"), "{expected}");
}

#[test]
#[cfg_attr(
    not(slurm_tests),
    ignore = "no Slurm here: sinfo is not installed (apt-get install slurm-wlm munge, then \
              scripts/slurm-local.sh); CI sets CULTURESIM_REQUIRE_SLURM=1"
)]
fn a_grid_gives_the_same_table_locally_and_as_a_slurm_array_job() {
    assert_slurm_up();
    let expected = local_table();
    let cluster = tempfile::tempdir().unwrap();
    let file = sweep_file(cluster.path(), 6.0, GRID_2X2);
    let out = sweep(
        &file,
        &["--slurm", "--slurm-args", "--job-name=culturesim-test"],
    );
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    assert_eq!(
        table(cluster.path()),
        expected,
        "Slurm and local tables differ"
    );
    let script = std::fs::read_to_string(cluster.path().join("out/sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-3"), "{script}");
    let mut tasks: Vec<String> = (0..4)
        .map(|k| {
            let meta = point_json(cluster.path(), k);
            meta["slurm_array_task_id"]
                .as_str()
                .unwrap_or_else(|| panic!("point {k} did not run under Slurm: {meta}"))
                .to_string()
        })
        .collect();
    tasks.sort();
    assert_eq!(tasks, ["0", "1", "2", "3"]);
    let logs = std::fs::read_dir(cluster.path().join("out/slurm"))
        .unwrap()
        .count();
    assert_eq!(logs, 4, "one log per task");
    // Everything is done: a second --slurm submits nothing.
    let again = sweep(&file, &["--slurm"]);
    assert_eq!(code(&again), 0, "{}", stderr(&again));
    assert!(
        stderr(&again).contains("nothing to submit"),
        "{}",
        stderr(&again)
    );
}

#[test]
fn a_restarted_sweep_runs_no_finished_point_again() {
    let dir = tempfile::tempdir().unwrap();
    let file = sweep_file(dir.path(), 2.0, GRID_2X2);
    assert_eq!(code(&sweep(&file, &["--jobs", "2"])), 0);
    let first = table(dir.path());
    let metas: Vec<_> = (0..4).map(|k| point_json(dir.path(), k)).collect();
    let out = sweep(&file, &["--jobs", "2"]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    assert!(
        stderr(&out).contains("4 already done, ran 0"),
        "{}",
        stderr(&out)
    );
    for (k, m) in metas.iter().enumerate() {
        assert_eq!(&point_json(dir.path(), k), m, "point {k} ran again");
    }
    // A half-written summary (as a killed writer would never leave, but a user might) is not
    // done: only that point runs again.
    std::fs::write(
        dir.path().join("out/points/2/summary.json"),
        "{\"engine\": ",
    )
    .unwrap();
    let out = sweep(&file, &[]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    assert!(
        stderr(&out).contains("3 already done, ran 1"),
        "{}",
        stderr(&out)
    );
    assert_eq!(table(dir.path()), first);
    // --collect writes the same table without running anything.
    std::fs::remove_file(dir.path().join("out/results.csv")).unwrap();
    assert_eq!(code(&sweep(&file, &["--collect"])), 0);
    assert_eq!(table(dir.path()), first);
}

#[test]
fn a_point_with_a_bad_value_fails_alone() {
    let dir = tempfile::tempdir().unwrap();
    let points = "[[points]]\n\"stimulus.pulse_rate_hz\" = 10\n\
                  [[points]]\n\"stimulus.pulse_rate_hz\" = -3\n\
                  [[points]]\n\"stimulus.pulse_rate_hz\" = 20\n\"run.seed\" = 5\n";
    let file = sweep_file(dir.path(), 2.0, points);
    let out = sweep(&file, &["--jobs", "2"]);
    assert_eq!(code(&out), 1, "{}", stderr(&out));
    assert!(stderr(&out).contains("point 1 failed"), "{}", stderr(&out));
    let text = table(dir.path());
    let rows: Vec<&str> = text.lines().collect();
    assert!(rows[0].starts_with("point,stimulus.pulse_rate_hz,run.seed,status,error,"));
    assert!(rows[1].starts_with("0,10,,ok,,"), "{text}");
    assert!(rows[2].starts_with("1,-3,,failed,"), "{text}");
    assert!(
        rows[2].contains("stimulus.pulse_rate_hz: must be within [0, 1000], got -3"),
        "{text}"
    );
    assert!(rows[3].starts_with("2,20,5,ok,,"), "{text}");
}

#[test]
fn a_bad_sweep_file_is_refused_naming_the_key_and_line() {
    // The generated file's lines 1–6 are scene, out, columns, [set] and its two keys; the
    // tail starts at line 7. (head, tail, what stderr must name, the line it must name)
    let cases = [
        (
            "",
            "[grid]\n\"stimulus.amplitudex\" = [1, 2]\n",
            "grid.stimulus.amplitudex",
            Some(8),
        ),
        ("", "[grid]\n\"run.seed\" = []\n", "grid.run.seed", Some(8)),
        ("", "[grid]\n", "grid: empty", None),
        (
            "",
            "\"plating.nope\" = 1\n[grid]\n\"run.seed\" = [1]\n",
            "set.plating.nope",
            Some(7),
        ),
        (
            "gpu_batch = 0\n",
            "[grid]\n\"run.seed\" = [1]\n",
            "gpu_batch",
            Some(1),
        ),
        (
            "colums = [\"x\"]\n",
            "[grid]\n\"run.seed\" = [1]\n",
            "unknown field `colums`",
            Some(1),
        ),
    ];
    for (head, tail, needle, line) in cases {
        let dir = tempfile::tempdir().unwrap();
        let file = sweep_file(dir.path(), 2.0, tail);
        let text = std::fs::read_to_string(&file).unwrap();
        std::fs::write(&file, format!("{head}{text}")).unwrap();
        let out = sweep(&file, &[]);
        crate::common::assert_bad_input(&out, needle);
        let err = stderr(&out);
        if let Some(line) = line {
            assert!(
                err.contains(&format!(":{line}:")) || err.contains(&format!("line {line}")),
                "{needle}: no line {line} in {err}"
            );
        }
        assert!(!dir.path().join("out").exists(), "ran despite a bad file");
    }
}

#[test]
fn a_sweep_killed_mid_way_resumes_to_the_same_table() {
    let points = "[grid]\n\"run.seed\" = [1, 2, 3, 4, 5, 6]\n";
    let reference = tempfile::tempdir().unwrap();
    let file = sweep_file(reference.path(), 2.0, points);
    assert_eq!(code(&sweep(&file, &["--jobs", "2"])), 0);

    let dir = tempfile::tempdir().unwrap();
    let file = sweep_file(dir.path(), 2.0, points);
    let mut child = Command::new(env!("CARGO_BIN_EXE_culturesim"))
        .args(["sweep", path_str(&file), "--jobs", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the sweep");
    let first = dir.path().join("out/points/0/summary.json");
    let t0 = Instant::now();
    while !first.exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().expect("kill the sweep"); // SIGKILL: no handler, no clean-up
    child.wait().unwrap();
    assert!(first.exists(), "the first point never finished");
    assert!(
        !dir.path().join("out/results.csv").exists(),
        "the sweep was not killed mid-way"
    );
    // The child it had started may still be running; the resumed sweep does not need it.
    let out = sweep(&file, &["--jobs", "2"]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    assert!(
        !stderr(&out).contains(" 0 already done"),
        "{}",
        stderr(&out)
    );
    assert_eq!(table(dir.path()), table(reference.path()));
}

/// `gpu_batch = K` packs the points that run on the GPU K at a time, in order, the strict and
/// relaxed ones apart; every other point runs alone.
#[test]
fn gpu_batch_packs_the_gpu_points_only() {
    let dir = tempfile::tempdir().unwrap();
    let points = "[[points]]\n\"run.engine\" = \"gpu\"\n                  [[points]]\n\"run.engine\" = \"gpu\"\n                  [[points]]\n\"run.engine\" = \"cpu\"\n                  [[points]]\n\"run.engine\" = \"gpu\"\n\"run.gpu_float\" = \"relaxed\"\n                  [[points]]\n\"run.engine\" = \"gpu\"\n                  [[points]]\n\"run.engine\" = \"gpu\"\n                  [[points]]\n\"run.seed\" = -1\n\"run.engine\" = \"gpu\"\n";
    let file = sweep_file(dir.path(), 2.0, points);
    let text = format!("gpu_batch = 2\n{}", std::fs::read_to_string(&file).unwrap());
    let sweep = culturesim::sweep::Sweep::parse(&text, &file).expect("valid sweep");
    assert_eq!(sweep.gpu_batch, 2);
    let all: Vec<usize> = (0..7).collect();
    // Point 6's scene does not load (a negative seed): it runs alone and fails with its error.
    assert_eq!(
        sweep.units(&all),
        vec![vec![0, 1], vec![2], vec![4, 5], vec![6], vec![3]]
    );
    // A Slurm task per unit: the batch's points run by one `--point A,B`.
    let script =
        culturesim::sweep::slurm::script(&sweep, &all, Path::new("/opt/culturesim")).unwrap();
    assert!(script.contains("#SBATCH --array=0-4\n"), "{script}");
    assert!(script.contains("POINTS=(0,1 2 4,5 6 3)\n"), "{script}");
    // Done points are not pending: what is left is packed.
    assert_eq!(sweep.units(&[1, 4, 5]), vec![vec![1, 4], vec![5]]);
    let alone =
        culturesim::sweep::Sweep::parse(&std::fs::read_to_string(&file).unwrap(), &file).unwrap();
    assert_eq!(alone.gpu_batch, 1);
    assert_eq!(alone.units(&[0, 1]), vec![vec![0], vec![1]]);
}

/// Points packed into one GPU engine give, each, the summary of their own run on a GPU engine
/// of their own (the machine's keys aside), and say which culture of the batch they were.
#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn points_in_one_gpu_batch_each_give_their_own_summary() {
    let grid = "[grid]\n\"run.seed\" = [1, 2, 3, 4]\n";
    let run = |batch: Option<usize>| {
        let dir = tempfile::tempdir().unwrap();
        let file = sweep_file(dir.path(), 3.0, grid);
        let text = std::fs::read_to_string(&file)
            .unwrap()
            .replace("\"run.engine\" = \"cpu\"", "\"run.engine\" = \"gpu\"");
        let head = batch.map_or(String::new(), |k| format!("gpu_batch = {k}\n"));
        std::fs::write(&file, format!("{head}{text}")).unwrap();
        let out = sweep(&file, &["--jobs", "1"]);
        assert_eq!(code(&out), 0, "{}", stderr(&out));
        let summaries: Vec<serde_json::Value> = (0..4)
            .map(|k| {
                let p = dir.path().join(format!("out/points/{k}/summary.json"));
                serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
            })
            .collect();
        (summaries, table(dir.path()))
    };
    let (alone, alone_table) = run(None);
    let (packed, packed_table) = run(Some(3));
    for k in 0..4 {
        let adapter = packed[k]["adapter"]
            .as_str()
            .unwrap_or_default()
            .to_string();
        if k < 3 {
            assert!(
                adapter.ends_with(&format!("culture {} of a batch of 3", k + 1)),
                "point {k}: {adapter}"
            );
        } else {
            assert!(!adapter.contains("batch"), "point 3 ran alone: {adapter}");
        }
        assert!(
            without_timing(&packed[k]) == without_timing(&alone[k]),
            "point {k}: the batched summary differs from its own run"
        );
        let spikes = packed[k]["spikes_total"].as_u64().unwrap_or(0);
        assert!(
            spikes > 100,
            "point {k}: too quiet to test: {spikes} spikes"
        );
    }
    assert_eq!(packed_table, alone_table);
}

/// A summary without the keys that differ between a batched and a lone run of the same point
/// (the adapter's name and the wall-clock timings).
fn without_timing(v: &serde_json::Value) -> serde_json::Value {
    let mut v = v.clone();
    for key in [
        "adapter",
        "build_seconds",
        "wall_seconds",
        "realtime_factor",
    ] {
        v.as_object_mut().unwrap().remove(key);
    }
    v
}

/// A batch larger than the adapter's buffers allow fails its points, each with an error naming
/// `gpu_batch` (here three rasters of 48 MB against llvmpipe's 128 MiB binding; one alone fits).
#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn a_gpu_batch_too_large_for_the_adapter_fails_naming_gpu_batch() {
    let dir = tempfile::tempdir().unwrap();
    let grid = "\"run.raster_capacity\" = 6000000\n[grid]\n\"run.seed\" = [1, 2, 3]\n";
    let file = sweep_file(dir.path(), 0.5, grid);
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("\"run.engine\" = \"cpu\"", "\"run.engine\" = \"gpu\"");
    std::fs::write(&file, format!("gpu_batch = 3\n{text}")).unwrap();
    let out = sweep(&file, &["--jobs", "1"]);
    assert_eq!(code(&out), 1, "{}", stderr(&out));
    let t = table(dir.path());
    for k in 0..3 {
        let row = t.lines().nth(1 + k).unwrap_or_default();
        assert!(
            row.contains("failed") && row.contains("gpu_batch") && row.contains("raster"),
            "point {k}: {row}"
        );
    }
}

/// `loop --fast` points in one GPU batch likewise give their own runs' summaries.
#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn loop_points_in_one_gpu_batch_each_give_their_own_summary() {
    let scene = crate::common::root().join("scenes/closed_loop_tracking.toml");
    let run = |batch: &str| {
        let dir = tempfile::tempdir().unwrap();
        let text = format!(
            "{batch}scene = {scene:?}\ncommand = \"loop\"\nout = \"out\"\n\
             columns = [\"final_total_motion\", \"spikes_total\"]\n\
             [set]\n\"loop.duration_s\" = 2.0\n\"run.engine\" = \"gpu\"\n\
             [grid]\n\"run.seed\" = [1, 2]\n",
            scene = path_str(&scene),
        );
        let file = dir.path().join("sweep.toml");
        std::fs::write(&file, text).unwrap();
        let out = sweep(&file, &["--jobs", "1"]);
        assert_eq!(code(&out), 0, "{}", stderr(&out));
        (0..2)
            .map(|k| {
                let p = dir.path().join(format!("out/points/{k}/summary.json"));
                let v: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
                without_timing(&v)
            })
            .collect::<Vec<_>>()
    };
    let (alone, packed) = (run(""), run("gpu_batch = 2\n"));
    for k in 0..2 {
        assert!(packed[k] == alone[k], "loop point {k} differs in a batch");
        assert!(packed[k]["spikes_total"].as_u64().unwrap_or(0) > 100);
    }
}

/// `--point` names points of the sweep, each once: anything else is refused before anything
/// runs (exit 2).
#[test]
fn a_bad_point_list_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let file = sweep_file(dir.path(), 1.0, "[grid]\n\"run.seed\" = [1, 2]\n");
    let out = sweep(&file, &["--point", "0,0"]);
    crate::common::assert_bad_input(&out, "--point 0: given twice");
    let out = sweep(&file, &["--point", "1,5"]);
    crate::common::assert_bad_input(&out, "--point 5: no such point: the sweep has 2");
    assert!(
        !dir.path().join("out").exists(),
        "ran despite a bad --point"
    );
}

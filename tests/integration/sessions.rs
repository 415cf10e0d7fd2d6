//! The session layer that `run`, `replay` and `loop` share. What is pinned:
//! - a `run` summary is the same, key for key, on the GPU engine (`strict`) and on the CPU
//!   engine — the engine's counts, the excitatory/inhibitory rates, every epoch's rates,
//!   `raster_dropped`, the backend's and the arm's records; only the keys that describe the
//!   machine (`engine`, `adapter`, `build_seconds`, `wall_seconds`, `realtime_factor`) differ;
//! - a `loop --fast` summary likewise (and the latencies, which `--fast` measures on the
//!   simulated clock);
//! - replaying a run's own LVM gives the run's whole backend and arm record;
//! - every summary counts neuron faults, and a run or loop with faults exits 1.

use serde_json::Value;

use crate::common::*;

/// Keys that describe the machine or the wall clock, not the simulation.
const MACHINE_KEYS: [&str; 5] = [
    "engine",
    "adapter",
    "build_seconds",
    "wall_seconds",
    "realtime_factor",
];

/// The summary without the machine's keys.
fn simulated(mut v: Value) -> Value {
    let m = v.as_object_mut().expect("a summary is an object");
    for k in MACHINE_KEYS {
        m.remove(k);
    }
    v
}

/// The first key whose values differ, with both sides.
fn first_difference(a: &Value, b: &Value) -> Option<String> {
    let (a, b) = (a.as_object()?, b.as_object()?);
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter().find_map(|k| {
        let (x, y) = (a.get(k), b.get(k));
        (x != y).then(|| {
            let show = |v: Option<&Value>| {
                let s = v.map_or("(absent)".to_string(), |v| v.to_string());
                s.chars().take(300).collect::<String>()
            };
            format!("key `{k}`: cpu {} | gpu {}", show(x), show(y))
        })
    })
}

fn run_summary(engine: &str, extra: &[&str]) -> Value {
    let mut args = vec![
        "run",
        "scenes/paper_left_right.toml",
        "--engine",
        engine,
        "--duration",
        "7",
        "--seed",
        "3",
    ];
    args.extend_from_slice(extra);
    json_of(&culturesim(&args))
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn a_gpu_run_summary_is_the_cpu_run_summary() {
    let cpu = run_summary("cpu", &[]);
    let gpu = run_summary("gpu", &[]);
    assert_eq!(gpu["engine"], "gpu", "{gpu}");
    assert!(cpu["rate_exc_hz"].as_f64().unwrap() > 0.0, "{cpu}");
    assert_eq!(cpu["raster_dropped"], 0);
    // The epochs cover the stimulation from 5 s.
    assert_eq!(cpu["epochs"].as_array().unwrap().len(), 2);
    let (cpu, gpu) = (simulated(cpu), simulated(gpu));
    if let Some(d) = first_difference(&cpu, &gpu) {
        panic!("run summaries differ: {d}");
    }
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn the_clustered_culture_runs_the_same_on_both_engines() {
    // 5 s spontaneous, then 10 s of pulses on pad 44: bursts and evoked keys on both.
    let run = |engine: &str| {
        let o = culturesim(&[
            "run",
            "scenes/clustered_culture.toml",
            "--engine",
            engine,
            "--duration",
            "15",
            "--set",
            "stimulus.epochs.0.duration_s=5",
        ]);
        assert!(o.status.success(), "{engine}: {}", stderr(&o));
        json_of(&o)
    };
    let (cpu, gpu) = (run("cpu"), run("gpu"));
    assert_eq!(gpu["engine"], "gpu", "{gpu}");
    assert!(cpu["spikes_total"].as_u64().unwrap() > 0, "{cpu}");
    assert!(!cpu["evoked"][0]["neurons"]["near"].is_null(), "{cpu}");
    let (cpu, gpu) = (simulated(cpu), simulated(gpu));
    if let Some(d) = first_difference(&cpu, &gpu) {
        panic!("run summaries differ: {d}");
    }
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn a_gpu_loop_summary_is_the_cpu_loop_summary() {
    let run = |engine: &str| {
        json_of(&culturesim(&[
            "loop",
            "scenes/closed_loop_tracking.toml",
            "--fast",
            "--engine",
            engine,
            "--duration",
            "6",
        ]))
    };
    let (cpu, gpu) = (run("cpu"), run("gpu"));
    assert_eq!(gpu["engine"], "gpu");
    assert!(!cpu["commands"].as_array().unwrap().is_empty(), "{cpu}");
    let (cpu, gpu) = (simulated(cpu), simulated(gpu));
    if let Some(d) = first_difference(&cpu, &gpu) {
        panic!("loop summaries differ: {d}");
    }
}

#[test]
fn replaying_a_runs_lvm_gives_its_whole_backend_and_arm_record() {
    let dir = tempfile::tempdir().unwrap();
    let lvm = dir.path().join("run.lvm");
    let run = run_summary("cpu", &["--lvm", path_str(&lvm)]);
    let replay = json_of(&culturesim(&[
        "replay",
        path_str(&lvm),
        "--scene",
        "scenes/paper_left_right.toml",
        "--seed",
        "3",
    ]));
    assert_eq!(replay["dish_states"], 7000);
    for key in [
        "channel_spike_counts",
        "commands",
        "total_motion",
        "final_total_motion",
        "arm_yaw_deg",
        "final_arm_yaw_deg",
    ] {
        assert_eq!(run[key], replay[key], "{key}");
    }
}

#[test]
fn faults_are_counted_by_run_and_loop_and_exit_1() {
    // A stimulus far beyond any membrane's range sends the stimulated cells' state out of the
    // finite range: each is reset and counted.
    let huge = "stimulus.amplitude_mv=1e30";
    let o = culturesim(&[
        "run",
        "scenes/paper_left_right.toml",
        "--engine",
        "cpu",
        "--duration",
        "6",
        "--set",
        huge,
    ]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    let s: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(s["faults"].as_u64().unwrap() > 0, "{s}");
    assert!(stderr(&o).contains("neuron faults"));
    let o = culturesim(&[
        "loop",
        "scenes/closed_loop_tracking.toml",
        "--fast",
        "--engine",
        "cpu",
        "--duration",
        "2",
        "--set",
        huge,
    ]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    let s: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(s["faults"].as_u64().unwrap() > 0, "{s}");
    // The loop summary carries the same engine counts as a run's.
    for key in [
        "steps",
        "spikes_total",
        "rate_exc_hz",
        "rate_inh_hz",
        "raster_dropped",
    ] {
        assert!(s.get(key).is_some(), "loop summary lacks {key}: {s}");
    }
}

#[test]
fn an_unstimulated_loop_has_no_faults() {
    let s = json_of(&culturesim(&[
        "loop",
        "scenes/closed_loop_tracking.toml",
        "--fast",
        "--engine",
        "cpu",
        "--duration",
        "1",
    ]));
    assert_eq!(s["faults"], 0);
}

#[test]
fn stimulating_the_reference_electrode_is_refused_naming_the_epoch() {
    let o = culturesim(&[
        "run",
        "scenes/paper_left_right.toml",
        "--engine",
        "cpu",
        "--duration",
        "1",
        "--set",
        "stimulus.epochs.1.pads=[\"15\", \"16\"]",
    ]);
    assert_bad_input(&o, "stimulus.epochs.1.pads");
    assert_bad_input(&o, "`15` is the reference electrode");
}

#[test]
fn bench_refuses_cultures_too_small_to_plate_naming_the_flag() {
    let o = culturesim(&["bench", "--neurons", "1", "--engine", "cpu"]);
    assert_bad_input(&o, "--neurons 1");
    assert_bad_input(&o, "[100,");
}

/// `bench --warmup`: a warm-up of fixed biological length, so two measurements cover the same
/// stretch of the culture (the same spikes, whatever the machine's speed); out of range refused
/// naming the flag.
#[test]
fn bench_with_a_biological_warmup_measures_the_same_window_every_time() {
    let args = [
        "bench",
        "--neurons",
        "3000",
        "--engine",
        "cpu",
        "--duration",
        "0.3",
        "--warmup",
        "0.25",
        "--json",
    ];
    let rows: Vec<serde_json::Value> = (0..2)
        .map(|_| {
            let o = culturesim(&args);
            assert_eq!(code(&o), 0, "{}", stderr(&o));
            json_of(&o)[0].clone()
        })
        .collect();
    for r in &rows {
        assert_eq!(r["warmup_bio_seconds"], 0.25, "{r}");
        assert!(r["mean_rate_hz"].as_f64().unwrap() > 0.0, "{r}");
        // The memory figures: the counted bytes, integrate's bandwidth from them, and the
        // machine's triad measured in the same run (a real measurement: positive, finite, and
        // below anything a 2026 machine reaches).
        assert_eq!(r["integrate_bytes_per_neuron_step"], 62, "{r}");
        let gbs = r["integrate_gbytes_per_s"]
            .as_f64()
            .expect("integrate GB/s");
        let triad = r["triad_gbytes_per_s"].as_f64().expect("triad GB/s");
        assert!(gbs > 0.0 && gbs.is_finite(), "{r}");
        assert!(triad > 0.1 && triad < 5000.0, "{r}");
    }
    assert_eq!(rows[0]["mean_rate_hz"], rows[1]["mean_rate_hz"]);
    let o = culturesim(&["bench", "--neurons", "3000", "--warmup", "1e9"]);
    assert_bad_input(&o, "--warmup 1000000000");
}

/// `bench --cultures`: K paper cultures (the CPU baseline here; the GPU batch where an adapter
/// is), the keys of its JSON rows, and a count out of range refused naming the flag.
#[test]
fn bench_cultures_reports_the_batch_and_refuses_a_bad_count() {
    let o = culturesim(&[
        "bench",
        "--cultures",
        "1,2",
        "--engine",
        "cpu",
        "--duration",
        "0.2",
        "--json",
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let rows = json_of(&o);
    let rows = rows.as_array().expect("a list of rows");
    assert_eq!(rows.len(), 2);
    for key in [
        "engine",
        "adapter",
        "cultures",
        "neurons",
        "synapses",
        "bio_seconds",
        "wall_seconds",
        "neuron_steps_per_s",
        "realtime_factor_per_culture",
        "mean_rate_hz",
    ] {
        assert!(rows[1].get(key).is_some(), "no `{key}` in {}", rows[1]);
    }
    assert_eq!(rows[1]["cultures"], 2);
    // Two cultures of different seeds, of about the paper's size each.
    let (one, two) = (
        rows[0]["neurons"].as_u64().unwrap(),
        rows[1]["neurons"].as_u64().unwrap(),
    );
    assert!(two > one && two < 3 * one, "{one} then {two} neurons");
    let o = culturesim(&["bench", "--cultures", "0", "--engine", "cpu"]);
    assert_bad_input(&o, "--cultures 0");
}

#[test]
fn a_run_shorter_than_one_step_is_refused_and_writes_no_lvm() {
    let dir = tempfile::tempdir().unwrap();
    let lvm = dir.path().join("zero.lvm");
    let o = culturesim(&[
        "run",
        "scenes/paper_left_right.toml",
        "--engine",
        "cpu",
        "--duration",
        "0.0001",
        "--lvm",
        path_str(&lvm),
    ]);
    assert_bad_input(&o, "shorter than one 1 ms step");
    assert!(!lvm.exists(), "an LVM of no rows was written");
    let o = culturesim(&[
        "loop",
        "scenes/closed_loop_tracking.toml",
        "--fast",
        "--engine",
        "cpu",
        "--duration",
        "0.0004",
    ]);
    assert_bad_input(&o, "shorter than one 1 ms step");
}

/// `run --lvm`, then the stimulation record beside it.
fn run_with_lvm(scene: &str, lvm: &std::path::Path) -> Value {
    json_of(&culturesim(&[
        "run",
        scene,
        "--engine",
        "cpu",
        "--duration",
        "20",
        "--lvm",
        path_str(lvm),
    ]))
}

#[test]
fn replay_takes_the_stimulation_from_the_recordings_own_record() {
    let dir = tempfile::tempdir().unwrap();
    let lvm = dir.path().join("run.lvm");
    let run = run_with_lvm("scenes/paper_left_right.toml", &lvm);
    let record = dir.path().join("run.stimulation.csv");
    let text = std::fs::read_to_string(&record).expect("the run wrote its stimulation record");
    assert!(
        text.starts_with("step,electrode,amplitude_mv\n5000,"),
        "{text:.200}"
    );
    // Without --scene: the record, not an assumed schedule, says what was stimulated.
    let o = culturesim(&["replay", path_str(&lvm)]);
    assert!(
        stderr(&o).contains("the recording's own record"),
        "{}",
        stderr(&o)
    );
    let replay = json_of(&o);
    assert!(!run["commands"].as_array().unwrap().is_empty());
    for key in ["channel_spike_counts", "commands", "total_motion"] {
        assert_eq!(run[key], replay[key], "{key}");
    }
    // A damaged record is an error naming its line.
    std::fs::write(&record, "step,electrode,amplitude_mv\n5000,99,30\n").unwrap();
    assert_bad_input(
        &culturesim(&["replay", path_str(&lvm)]),
        "run.stimulation.csv:2",
    );
}

#[test]
fn a_recording_without_a_record_or_scene_is_replayed_unstimulated() {
    let dir = tempfile::tempdir().unwrap();
    let lvm = dir.path().join("quiet.lvm");
    let run = run_with_lvm("scenes/control_no_stimulation.toml", &lvm);
    std::fs::remove_file(dir.path().join("quiet.stimulation.csv")).unwrap();
    let o = culturesim(&["replay", path_str(&lvm)]);
    assert!(
        stderr(&o).contains("replayed as unstimulated"),
        "{}",
        stderr(&o)
    );
    let replay = json_of(&o);
    // The plain detector: what the unstimulated run's own backend detected, on every pad (the
    // paper's schedule would have blanked the left pads from 5 s).
    assert_eq!(run["channel_spike_counts"], replay["channel_spike_counts"]);
    // With --scene, the scene's schedule is used instead, and it changes what is detected.
    let o = culturesim(&[
        "replay",
        path_str(&lvm),
        "--scene",
        "scenes/paper_left_right.toml",
    ]);
    assert!(
        stderr(&o).contains("the scene's schedule"),
        "{}",
        stderr(&o)
    );
    let scheduled = json_of(&o);
    assert_ne!(
        run["channel_spike_counts"],
        scheduled["channel_spike_counts"]
    );
}

//! `culturesim loop`: the closed loop tracks a target, is deterministic, and its outputs hold.

use crate::common::*;

const TRACKING: &str = "scenes/closed_loop_tracking.toml";

fn fast_loop(extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["loop", TRACKING, "--fast", "--engine", "cpu"];
    args.extend_from_slice(extra);
    json_of(&culturesim(&args))
}

#[test]
fn tracking_settles_on_the_target_on_either_side_for_several_seeds() {
    for seed in ["1", "2", "3"] {
        for az in ["-30", "25", "40"] {
            let target = format!("camera.target_azimuth_deg={az}");
            let s = fast_loop(&["--seed", seed, "--set", &target]);
            let err = s["tracking_error_deg"].as_f64().unwrap();
            assert!(
                err.abs() <= 10.0,
                "seed {seed}, target {az}°: error {err}° ({:?})",
                s["camera_azimuth_deg"]
            );
            // It got there by turning: the commands went the target's way.
            let want = if az.starts_with('-') { "left" } else { "right" };
            let first = s["commands"][0]["command"].as_str().unwrap();
            assert_eq!(first, want, "seed {seed}, target {az}°");
            assert_eq!(s["mode"], "fast");
            assert_eq!(s["realtime"]["steps"], 30_000);
        }
    }
}

#[test]
fn without_the_culture_responding_the_arm_does_not_track() {
    // The artefact-only control in the loop: the stimulus reaches the pad signals only, the
    // backend suppresses it, and the arm stays near where it started.
    let s = fast_loop(&["--set", "stimulus.target=readout"]);
    let az = s["final_camera_azimuth_deg"].as_f64().unwrap();
    assert!(az.abs() <= 6.0, "moved to {az}° without the culture");
}

#[test]
fn fast_twice_gives_identical_commands_and_trajectories_and_real_time_agrees() {
    let a = fast_loop(&["--seed", "7", "--duration", "12"]);
    let b = fast_loop(&["--seed", "7", "--duration", "12"]);
    for key in [
        "commands",
        "arm_yaw_deg",
        "camera_azimuth_deg",
        "total_motion",
    ] {
        assert_eq!(a[key], b[key], "{key}");
    }
    assert!(!a["commands"].as_array().unwrap().is_empty());
    // Real time runs the same logic: the same commands, paced by the wall clock (5 s).
    let rt = json_of(&culturesim(&[
        "loop",
        TRACKING,
        "--engine",
        "cpu",
        "--seed",
        "7",
        "--duration",
        "5",
    ]));
    let fast5 = fast_loop(&["--seed", "7", "--duration", "5"]);
    assert_eq!(rt["mode"], "realtime");
    assert_eq!(rt["commands"], fast5["commands"]);
    assert_eq!(rt["realtime"]["steps"], 5000);
    assert!(rt["wall_seconds"].as_f64().unwrap() >= 5.0);
}

#[test]
fn loop_records_frames_and_decisions_to_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let mcap_path = dir.path().join("loop.mcap");
    let plots = dir.path().join("plots");
    let s = fast_loop(&[
        "--duration",
        "4",
        "--record",
        path_str(&mcap_path),
        "--plots",
        path_str(&plots),
    ]);
    for name in [
        "tracking.png",
        "total_motion.png",
        "raster.png",
        "pad_traces.png",
        "activation.png",
    ] {
        let img = image::open(plots.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(img.width() > 100 && img.height() > 100, "{name}");
        if name != "tracking.png" {
            assert!(plots.join(name).with_extension("svg").is_file(), "{name}");
        }
    }
    let bytes = std::fs::read(&mcap_path).unwrap();
    let mut counts = std::collections::BTreeMap::<String, u64>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
    }
    let frames = s["frames"].as_u64().unwrap();
    assert_eq!(frames, 120, "30 fps for 4 s");
    assert_eq!(counts["/camera"], frames);
    assert_eq!(counts["/perception"], frames);
    assert_eq!(counts["/dish_state"], 4000);
    assert_eq!(counts["/arm_state"], 20);
    assert_eq!(
        counts.get("/command").copied().unwrap_or(0),
        s["commands"].as_array().unwrap().len() as u64
    );
}

#[test]
fn a_folder_of_images_drives_the_stimulation() {
    let dir = tempfile::tempdir().unwrap();
    // Red on the right half of every frame.
    for k in 0..3 {
        let img = image::RgbImage::from_fn(40, 30, |x, _| {
            if x >= 28 {
                image::Rgb([230, 20, 20])
            } else {
                image::Rgb([20, 90, 200])
            }
        });
        img.save(dir.path().join(format!("f{k}.png"))).unwrap();
    }
    let spec = format!("dir:{}", dir.path().display());
    let s = fast_loop(&["--duration", "8", "--camera", &spec]);
    assert_eq!(s["stimulated_right_fraction"], 1.0);
    assert_eq!(s["stimulated_left_fraction"], 0.0);
    // The images do not follow the arm, so it keeps turning right.
    let cmds = s["commands"].as_array().unwrap();
    assert!(cmds.len() >= 10, "{cmds:?}");
    assert!(cmds.iter().all(|c| c["command"] == "right"), "{cmds:?}");
}

#[test]
fn bad_loop_arguments_are_clear_errors() {
    assert_bad_input(
        &culturesim(&["loop", TRACKING, "--fast", "--camera", "usb:0"]),
        "--camera usb:0",
    );
    // clap's usage error for a value outside the `ValueEnum`: names the value, the flag and
    // the values it takes.
    let o = culturesim(&["loop", TRACKING, "--fast", "--arm", "ur5"]);
    assert_bad_input(&o, "'ur5'");
    assert_bad_input(&o, "--arm");
    assert_bad_input(&o, "manus-sim");
    assert_bad_input(
        &culturesim(&[
            "loop",
            TRACKING,
            "--fast",
            "--camera",
            "dir:/nonexistent/frames",
        ]),
        "/nonexistent/frames",
    );
    assert_bad_input(
        &culturesim(&[
            "loop",
            TRACKING,
            "--fast",
            "--set",
            "perception.min_fraction=2",
        ]),
        "perception.min_fraction",
    );
    assert_bad_input(
        &culturesim(&["loop", TRACKING, "--fast", "--set", "loop.batch_ms=0"]),
        "loop.batch_ms",
    );
    assert_bad_input(
        &culturesim(&["loop", TRACKING, "--fast", "--can-log", "x.log"]),
        "--can",
    );
}

#[test]
fn ctrl_c_stops_the_loop_and_leaves_valid_files() {
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("s.json");
    let rec = dir.path().join("r.mcap");
    let out = interrupt_once_writing(
        &[
            "loop",
            TRACKING,
            "--engine",
            "cpu",
            "--duration",
            "600",
            "--record",
            path_str(&rec),
            "--summary",
            path_str(&summary),
        ],
        &rec,
        std::time::Duration::from_millis(500),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(s["interrupted"], true);
    let steps = s["realtime"]["steps"].as_u64().unwrap();
    assert!(steps > 0 && steps < 600_000, "{steps}");
    // The recording is finished: readable to the end, with a dish state per step.
    let bytes = std::fs::read(&rec).unwrap();
    let n = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/dish_state")
        .count() as u64;
    assert_eq!(n, steps);
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "no summary section"
    );
}

#[test]
fn the_loop_tracks_through_the_manus_driver_and_emulator_with_a_valid_can_log() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("can.log");
    let sim = fast_loop(&[]);
    let manus = fast_loop(&["--arm", "manus-sim", "--can-log", path_str(&log)]);
    assert_eq!(manus["arm"], "manus-sim");
    let err = manus["tracking_error_deg"].as_f64().unwrap();
    assert!(err.abs() <= 10.0, "{:?}", manus["camera_azimuth_deg"]);
    // As the simulated arm does: the same decisions (the driver lags the simulated arm by at
    // most a couple of bus cycles, which the camera's view does not notice here).
    assert_eq!(manus["commands"], sim["commands"]);
    let (a, b) = (
        manus["final_camera_azimuth_deg"].as_f64().unwrap(),
        sim["final_camera_azimuth_deg"].as_f64().unwrap(),
    );
    assert!((a - b).abs() <= 2.0, "{a} vs {b}");
    // Every line of the log is a valid candump frame of the Manus protocol's identifiers.
    let text = std::fs::read_to_string(&log).unwrap();
    let mut n = 0;
    for line in text.lines() {
        let rec = culturesim::drivers::manus::candump::parse_line(line)
            .unwrap_or_else(|e| panic!("bad log line {line:?}: {e}"));
        let ids = culturesim::drivers::manus::protocol::Ids::default();
        let f = &rec.frame;
        let valid = if [0x350, 0x360, 0x37F].contains(&f.id()) {
            culturesim::drivers::manus::protocol::decode_arm(f, &ids).is_ok()
        } else {
            culturesim::drivers::manus::protocol::decode_pc(f, &ids).is_ok()
        };
        assert!(valid, "{line}");
        n += 1;
    }
    // 30 s of 60 ms cycles: three arm frames and one reply each.
    assert!(n >= 4 * 490, "{n} frames");
}

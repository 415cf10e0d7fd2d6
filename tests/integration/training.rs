//! Training protocols (`[training]`): the scene table's checks name the key and file; the
//! protocol's decisions do not depend on the engine batch or how a caller splits the run; a
//! yoked cycle lasts what it is given and a contingent one stops when its criterion holds;
//! `culturesim run` on such a scene ends with the protocol and reports it; and, on fixed seeds,
//! the experiments' findings that the book reports (shortened): contingent learning with STDP
//! and not without, and the tetanus's pathway changes.

use culturesim::scene::{LoadedScene, load_scene};
use culturesim::simulation::training::TrainingReport;
use culturesim::simulation::{Simulation, SimulationOptions};

use crate::common::*;

const CONTINGENT: &str = "scenes/training_contingent.toml";
const TETANUS: &str = "scenes/training_tetanus.toml";

/// A short contingent protocol: 5 baseline stimuli, 3 cycles of at most 30, 5 s rests.
const SHORT: &[&str] = &[
    "training.start_s=4",
    "training.baseline_stimuli=5",
    "training.cycles=3",
    "training.max_stimuli=30",
    "training.rest_s=5",
];

fn loaded(path: &str, sets: &[&str], seed: u64) -> LoadedScene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    load_scene(Some(&root().join(path)), &sets, Some(seed)).expect("valid scene")
}

/// Run the protocol to its end in calls of `chunk` steps.
fn train(scene: &LoadedScene, chunk: u64) -> TrainingReport {
    let mut sim = Simulation::open(
        scene.clone(),
        SimulationOptions {
            engine: Some(culturesim::scene::EngineChoice::Cpu),
            ..Default::default()
        },
        &mut |_| {},
    )
    .expect("the simulation opens");
    while sim.training_done() == Some(false) {
        sim.advance(chunk, None).unwrap();
    }
    sim.training().expect("a training report")
}

#[test]
fn bad_training_keys_are_named_with_the_file() {
    for (set, key) in [
        ("training.rate_hz=0", "training.rate_hz"),
        ("training.window_end_ms=2000", "training.window_end_ms"),
        ("training.window_start_ms=70", "training.window_end_ms"),
        ("training.probe=[\"15\"]", "training.probe"),
        ("training.probe=[]", "training.probe"),
        ("training.response=[\"44\"]", "training.response"),
        ("training.response=[\"99\"]", "training.response"),
        (
            "training.criterion_responses=11",
            "training.criterion_responses",
        ),
        ("training.protocol=\"yoked\"", "training.yoked_stimuli"),
        ("training.protocol=\"tetanus\"", "training.tetanus"),
        ("training.protocol=\"sometimes\"", "training.protocol"),
        ("training.cycles=0", "training.cycles"),
        ("training.min_spikes=0", "training.min_spikes"),
        ("training.colour=1", "colour"),
    ] {
        let o = culturesim(&["run", CONTINGENT, "--set", set, "--duration", "1"]);
        assert_bad_input(&o, key);
        let err = stderr(&o);
        assert!(
            err.contains("training_contingent.toml") || err.contains("--set"),
            "{set}: {err}"
        );
    }
}

#[test]
fn decisions_do_not_depend_on_batches_or_chunks() {
    let a = train(&loaded(CONTINGENT, SHORT, 3), 10_000);
    let mut sets = SHORT.to_vec();
    sets.push("run.batch_steps=37");
    let b = train(&loaded(CONTINGENT, &sets, 3), 611);
    assert_eq!(a, b);
    assert!(a.complete);
    assert_eq!(a.cycles.len(), 3);
    assert_eq!(a.baseline.as_ref().unwrap().stimuli, 5);
    for c in &a.cycles {
        // A contingent cycle stops at its criterion, or at its most stimuli.
        match c.stimuli_to_criterion {
            Some(n) => assert_eq!(n, c.stimuli, "{c:?}"),
            None => assert_eq!(c.stimuli, 30, "{c:?}"),
        }
        assert!(c.responses <= c.stimuli);
    }
    // The rest: a cycle starts 5 s after the last stimulus of the one before.
    for w in a.cycles.windows(2) {
        let last = w[0].start_s + (w[0].stimuli - 1) as f64;
        assert!((w[1].start_s - last - 5.0).abs() < 1e-9, "{w:?}");
    }
}

#[test]
fn yoked_cycles_last_what_they_are_given() {
    let mut sets = SHORT.to_vec();
    sets.extend([
        "training.protocol=\"yoked\"",
        "training.response=[\"45\"]",
        "training.yoked_stimuli=[4, 9, 2]",
    ]);
    let r = train(&loaded(CONTINGENT, &sets, 3), 5000);
    let got: Vec<u32> = r.cycles.iter().map(|c| c.stimuli).collect();
    assert_eq!(got, [4, 9, 2]);
    assert_eq!(r.response, ["45"]);
    assert_eq!(r.stimuli, 5 + 15);
}

#[test]
fn run_ends_with_the_protocol_and_reports_it() {
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("s.json");
    let mut args = vec!["run", CONTINGENT, "--engine", "cpu", "--seed", "3"];
    for s in SHORT {
        args.extend(["--set", s]);
    }
    args.extend(["--summary", path_str(&summary)]);
    let o = culturesim(&args);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let t = &j["training"];
    assert_eq!(t["complete"], true);
    assert_eq!(t["cycles"].as_array().unwrap().len(), 3);
    assert_eq!(j["interrupted"], false);
    // It ran no longer than the protocol: the last stimulus plus one interval.
    let last =
        t["cycles"][2]["start_s"].as_f64().unwrap() + t["cycles"][2]["stimuli"].as_f64().unwrap();
    assert!(
        (j["bio_seconds"].as_f64().unwrap() - last).abs() < 1e-6,
        "{j}"
    );
    // The same numbers as the library's.
    let lib = train(&loaded(CONTINGENT, SHORT, 3), 10_000);
    assert_eq!(t, &serde_json::to_value(&lib).unwrap());
}

/// Summary of a `culturesim run` of `scene` with `sets`, on the CPU engine.
fn run_summary(scene: &str, seed: u64, sets: &[&str]) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("s.json");
    let seed = seed.to_string();
    let mut args = vec!["run", scene, "--engine", "cpu", "--seed", &seed];
    for s in sets {
        args.extend(["--set", s]);
    }
    args.extend(["--summary", path_str(&summary)]);
    let o = culturesim(&args);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap()
}

/// Shahaf and Marom, shortened (8 cycles, 30 s rests, at most 150 stimuli), seed 1: with STDP
/// the stimuli to criterion fall (slope < 0) and faster than with STDP off, whose first cycle
/// is the same (126 stimuli: at this time scale STDP changes the responses only slowly). This
/// pins seed 1 only: over seeds 1–5 at full size the book finds no consistent difference
/// between STDP on and off ([Training experiments], `scripts/training_experiments.sh`).
#[test]
fn contingent_seed_1_falls_faster_with_stdp_than_without_on_that_seed_only() {
    let short = [
        "training.cycles=8",
        "training.rest_s=30",
        "training.max_stimuli=150",
    ];
    let on = run_summary(CONTINGENT, 1, &short);
    let mut off_sets = short.to_vec();
    off_sets.push("plasticity.stdp.enabled=false");
    let off = run_summary(CONTINGENT, 1, &off_sets);
    let slope = |j: &serde_json::Value| {
        j["training"]["learning"]["slope_per_cycle"]
            .as_f64()
            .unwrap()
    };
    let first = |j: &serde_json::Value| j["training"]["cycles"][0]["stimuli"].as_u64().unwrap();
    assert_eq!(first(&on), first(&off));
    assert!(
        slope(&on) < 0.0 && slope(&on) < slope(&off) - 5.0,
        "slope with STDP {} against {} without: {} / {}",
        slope(&on),
        slope(&off),
        on["training"]["cycles"],
        off["training"]["cycles"]
    );
}

/// Jimbo et al.'s tetanus (`scenes/training_tetanus.toml`), seed 1: a share of the pathways
/// goes up and another down, as after Jimbo's tetanus, but the same shares without the tetanus
/// (4 and 4 of 11 against 3 and 4; mean relative change +0.09 against −0.01): the changes are
/// the culture's fluctuation, not the tetanus's (the book's finding over seeds 1–5,
/// [Training experiments]). It fails if the tetanus comes to differ from no tetanus by more
/// than one pathway up or down, or by 0.15 in the mean change.
#[test]
fn tetanus_seed_1_changes_no_more_than_without_it() {
    let mean_change = |j: &serde_json::Value| {
        let p = j["training"]["tetanus"]["pathways"].as_array().unwrap();
        let c: Vec<f64> = p.iter().filter_map(|p| p["change"].as_f64()).collect();
        c.iter().sum::<f64>() / c.len() as f64
    };
    let count = |j: &serde_json::Value, k: &str| j["training"]["tetanus"][k].as_i64().unwrap();
    let tetanus = run_summary(TETANUS, 1, &[]);
    let none = run_summary(
        TETANUS,
        1,
        &["training.tetanus_bursts=0", "training.rest_s=110"],
    );
    assert_eq!(
        tetanus["training"]["tetanus"]["pathways"]
            .as_array()
            .unwrap()
            .len(),
        12
    );
    assert_eq!(tetanus["bio_seconds"], none["bio_seconds"]);
    let (t, n) = (mean_change(&tetanus), mean_change(&none));
    let show = format!(
        "tetanus {t:+.2} ({} up, {} down), none {n:+.2} ({} up, {} down)",
        count(&tetanus, "potentiated"),
        count(&tetanus, "depressed"),
        count(&none, "potentiated"),
        count(&none, "depressed")
    );
    assert!(
        count(&tetanus, "potentiated") >= 1 && count(&tetanus, "depressed") >= 1,
        "{show}"
    );
    for k in ["potentiated", "depressed"] {
        assert!((count(&tetanus, k) - count(&none, k)).abs() <= 1, "{show}");
    }
    assert!((t - n).abs() < 0.15, "{show}");
}

/// The paper's Figure 3 with STDP on, seed 1: the arm still moves left then right, and the
/// rightward move is not the slower one (10.6 s to +50 against 12.0 s to −50; over seeds 1–5
/// the right move is the slower on 2, as with STDP off: the book's Figure 3 question).
#[test]
fn figure3_with_stdp_moves_both_ways_and_right_is_not_slower() {
    let j = run_summary(
        "scenes/paper_left_right.toml",
        1,
        &["plasticity.stdp.enabled=true"],
    );
    let tm: Vec<(f64, f64)> = j["total_motion"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    let at = |t: f64| tm.iter().rfind(|p| p.0 <= t).map_or(0.0, |p| p.1);
    // Seconds from `start` until the motion since then reaches `target` (±).
    let time_to = |start: f64, target: f64| {
        let base = at(start);
        tm.iter()
            .find(|p| {
                p.0 > start && p.0 <= start + 20.0 && (p.1 - base) * target.signum() >= target.abs()
            })
            .map(|p| p.0 - start)
    };
    let (left, right) = (at(25.0) - at(5.0), at(55.0) - at(35.0));
    assert!(left < -50.0 && right > 50.0, "left {left}, right {right}");
    let (tl, tr) = (time_to(5.0, -50.0).unwrap(), time_to(35.0, 50.0).unwrap());
    assert!(tr <= tl, "right took {tr} s to +50, left {tl} s to −50");
}

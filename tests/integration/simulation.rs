//! The library's `Simulation` (what `culturesim run` and the Python package step): chunks of
//! any size against one run, the caller's stimulation, drugs applied while it runs against the
//! same application in the scene, checkpoints, and the NWB history.

use culturesim::scene::{LoadedScene, load_scene};
use culturesim::simulation::{Chunk, Simulation, SimulationOptions};

use crate::common::root;

fn scene(sets: &[&str]) -> LoadedScene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    load_scene(
        Some(&root().join("scenes/paper_left_right.toml")),
        &sets,
        Some(3),
    )
    .expect("the default scene loads")
}

fn open(loaded: &LoadedScene, history: bool) -> Simulation {
    Simulation::open(
        loaded.clone(),
        SimulationOptions {
            engine: Some(culturesim::scene::EngineChoice::Cpu),
            every_spike: true,
            history: history.then_some(None),
            ..Default::default()
        },
        &mut |_| {},
    )
    .expect("the simulation opens")
}

fn run(sim: &mut Simulation, steps: u64) -> Chunk {
    let mut c = Chunk::default();
    assert_eq!(sim.advance(steps, Some(&mut c)).unwrap(), steps);
    c
}

#[test]
fn chunks_of_any_size_are_one_run() {
    let loaded = scene(&[]);
    let one = run(&mut open(&loaded, false), 1500);
    assert!(one.spikes_neuron.len() > 50, "too few spikes to compare");
    let mut sim = open(&loaded, false);
    let mut spikes = Vec::new();
    let mut pads = Vec::new();
    for n in [1, 2, 97, 400, 1000] {
        let c = run(&mut sim, n);
        spikes.extend(
            c.spikes_t_ms
                .iter()
                .zip(&c.spikes_neuron)
                .map(|(&t, &i)| (t, i)),
        );
        pads.extend(c.pads);
    }
    let whole: Vec<_> = one
        .spikes_t_ms
        .iter()
        .zip(&one.spikes_neuron)
        .map(|(&t, &i)| (t, i))
        .collect();
    assert_eq!(spikes, whole);
    assert_eq!(pads, one.pads);
    assert_eq!(sim.time_ms(), 1500);
}

#[test]
fn a_drug_applied_while_running_is_the_scene_application() {
    let mut live = open(&scene(&[]), false);
    run(&mut live, 1200);
    live.apply_drug("cnqx", 5.0, 0.3).unwrap();
    let after = run(&mut live, 1500);
    let scheduled = scene(&[
        "pharmacology.applications=[{drug = \"cnqx\", concentration = 5.0, start_s = 1.2, \
         wash_in_s = 0.3}]",
    ]);
    let mut reference = open(&scheduled, false);
    run(&mut reference, 1200);
    let expected = run(&mut reference, 1500);
    assert_eq!(after.spikes_neuron, expected.spikes_neuron);
    assert_eq!(after.spikes_t_ms, expected.spikes_t_ms);
    assert_eq!(after.pads, expected.pads);
    // And it did something.
    let mut untreated = open(&scene(&[]), false);
    run(&mut untreated, 1200);
    assert_ne!(run(&mut untreated, 1500).spikes_neuron, after.spikes_neuron);
    let bad = live
        .apply_drug("caffeine", 1.0, 0.0)
        .unwrap_err()
        .to_string();
    assert!(bad.contains("caffeine"), "{bad}");
}

#[test]
fn a_checkpoint_gives_the_same_future() {
    let mut sim = open(&scene(&[]), true);
    run(&mut sim, 900);
    let cp = sim.save_state().unwrap();
    sim.stimulate(&["44".into(), "45".into()], Some(70.0))
        .unwrap();
    let a = run(&mut sim, 600);
    let summary_a = serde_json::to_value(sim.summary()).unwrap();
    sim.restore_state(&cp).unwrap();
    assert_eq!(sim.time_ms(), 900);
    sim.stimulate(&["44".into(), "45".into()], Some(70.0))
        .unwrap();
    let b = run(&mut sim, 600);
    assert_eq!(a, b);
    let summary_b = serde_json::to_value(sim.summary()).unwrap();
    for key in [
        "steps",
        "spikes_total",
        "commands",
        "total_motion",
        "bursts",
        "epochs",
    ] {
        assert_eq!(summary_a[key], summary_b[key], "{key}");
    }
    // The history was cut back: 1500 steps of 60 pads, not 2100.
    let dir = sim.history_folder().unwrap();
    let len = std::fs::metadata(dir.join("pads.f32")).unwrap().len();
    assert_eq!(len, 1500 * 60 * 4);
}

#[test]
fn a_checkpoint_gives_the_same_extracellular_samples() {
    // The readout keeps state of its own (waveforms still to come, the background noise's
    // filters, a pulse's artefact residual): a checkpoint taken just after a pulse must bring
    // it back, or the samples after a restore differ (they did, by up to 8 µV).
    let mut sim = open(&scene(&["readout.model=\"extracellular\""]), false);
    run(&mut sim, 300);
    sim.stimulate(&["44".into()], Some(30.0)).unwrap();
    run(&mut sim, 1);
    let cp = sim.save_state().unwrap();
    let samples = |sim: &mut Simulation| {
        let mut c = Chunk {
            want_samples: true,
            ..Chunk::default()
        };
        assert_eq!(sim.advance(40, Some(&mut c)).unwrap(), 40);
        c.samples
    };
    let a = samples(&mut sim);
    sim.restore_state(&cp).unwrap();
    let b = samples(&mut sim);
    assert_eq!(a.len(), 40 * 25 * 60);
    assert!(
        a.iter().any(|x| x.abs() > 100.0),
        "no artefact or spike in the samples"
    );
    if let Some(i) = (0..a.len()).find(|&i| a[i] != b[i]) {
        panic!(
            "sample {} of electrode {}: {} µV the first time, {} µV after the restore",
            i / 60,
            i % 60,
            a[i],
            b[i]
        );
    }
}

#[test]
fn a_simulation_writing_files_cannot_go_back() {
    let dir = tempfile::tempdir().unwrap();
    let mut sim = Simulation::open(
        scene(&[]),
        SimulationOptions {
            spikes: Some(dir.path().join("s.csv")),
            ..Default::default()
        },
        &mut |_| {},
    )
    .unwrap();
    let cp = sim.save_state().unwrap();
    run(&mut sim, 10);
    let e = sim.restore_state(&cp).unwrap_err().to_string();
    assert!(e.contains("writes files"), "{e}");
}

#[test]
fn the_callers_stimulation_is_checked_and_evokes_spikes() {
    let quiet_scene = scene(&["stimulus.epochs.1.pads=\"none\""]);
    let mut quiet = open(&quiet_scene, false);
    run(&mut quiet, 1000);
    let before = run(&mut quiet, 50);
    let mut pulsed = open(&quiet_scene, false);
    run(&mut pulsed, 1000);
    pulsed
        .stimulate(
            &["44".into(), "45".into(), "54".into(), "55".into()],
            Some(80.0),
        )
        .unwrap();
    let after = run(&mut pulsed, 50);
    assert!(
        after.spikes_neuron.len() > before.spikes_neuron.len() + 5,
        "{} spikes after the pulse, {} without",
        after.spikes_neuron.len(),
        before.spikes_neuron.len()
    );
    for (pads, needle) in [
        (vec!["99".to_string()], "99"),
        (vec!["15".to_string()], "reference"),
    ] {
        let e = pulsed.stimulate(&pads, None).unwrap_err().to_string();
        assert!(e.contains(needle), "{e}");
    }
    let e = pulsed
        .set_stimulus(&["44".into()], &[1.0, f32::NAN], 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("value 1 is NaN"), "{e}");
}

#[test]
fn a_waveform_across_batches_is_the_same_given_in_parts() {
    let loaded = scene(&["stimulus.epochs.1.pads=\"none\""]);
    let pads: Vec<String> = ["33", "34", "43"].iter().map(|s| s.to_string()).collect();
    // 250 steps of a ramp, two columns' worth given as one: the same on every pad.
    let wave: Vec<f32> = (0..250).map(|k| 20.0 + (k % 50) as f32).collect();
    let mut whole = open(&loaded, false);
    run(&mut whole, 1000);
    whole.set_stimulus(&pads, &wave, 1).unwrap();
    let a = run(&mut whole, 400);
    let mut parts = open(&loaded, false);
    run(&mut parts, 1000);
    let mut b = Chunk::default();
    for (lo, hi) in [(0, 100), (100, 230), (230, 250)] {
        parts.set_stimulus(&pads, &wave[lo..hi], 1).unwrap();
        let c = run(&mut parts, (hi - lo) as u64);
        b.spikes_neuron.extend(c.spikes_neuron);
        b.pads.extend(c.pads);
    }
    let rest = run(&mut parts, 150);
    b.spikes_neuron.extend(rest.spikes_neuron);
    b.pads.extend(rest.pads);
    assert_eq!(a.spikes_neuron, b.spikes_neuron);
    assert_eq!(a.pads, b.pads);
    // A later call replaces an earlier one on the pads both name.
    let mut over = open(&loaded, false);
    run(&mut over, 1000);
    over.set_stimulus(&pads, &vec![99.0; 250], 1).unwrap();
    over.set_stimulus(&pads, &wave, 1).unwrap();
    let c = run(&mut over, 400);
    assert_eq!(c.pads, a.pads);
}

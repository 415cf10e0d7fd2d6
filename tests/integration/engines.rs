//! Engine behaviour on the CPU engine (GPU parity is in `parity`): thread-count independence,
//! determinism, save/restore, stimulation raising activity near the stimulated pads, readout
//! locality, and the `run` command's LVM file and summary.

use culturesim::engine::cpu::CpuEngine;
use culturesim::engine::{BatchOutput, Engine, Network};

use crate::common::*;
use crate::parity::run;

fn paper() -> (culturesim::culture::Culture, Network) {
    let scene = scene_with(&[]);
    let c = build(scene.clone()).culture;
    let net = Network::from_culture(&c, &scene).unwrap();
    (c, net)
}

fn quiet(_: u64, _: usize) -> f32 {
    0.0
}

#[test]
fn ring_marks_leave_every_bit_as_reading_every_ring_cell_does() {
    // A culture above the marks' threshold (about 40 000 neurons), busy enough that some
    // blocks of a slot receive input and most do not; with stimulation on a few pads, and a
    // save and restore half-way (which marks every block).
    let scene = scene_with(&["dish.size_um=9180"]);
    let c = build(scene.clone()).culture;
    let net = Network::from_culture(&c, &scene).unwrap();
    assert!(net.neurons() >= 32_768, "{}", net.neurons());
    let pads = |first: u64, pad: usize| {
        if pad.is_multiple_of(7) && (300..310).contains(&(first % 500)) {
            40.0
        } else {
            0.0
        }
    };
    let go = |mut e: CpuEngine| {
        let mut outs = run(&mut e, 700, 100, &pads);
        let saved = e.save_state().unwrap();
        let mut again = CpuEngine::new(e.network().clone(), 1 << 20);
        again.restore_state(&saved).unwrap();
        outs.extend(run(&mut again, 700, 100, &pads));
        (outs, again.save_state().unwrap())
    };
    let marked = CpuEngine::new(net.clone(), 1 << 20);
    assert!(marked.has_ring_marks());
    let (a, sa) = go(marked);
    let (b, sb) = go(CpuEngine::new(net, 1 << 20).without_ring_marks());
    let spikes: usize = a.iter().map(|o| o.spikes.len()).sum();
    assert!(
        spikes > 1000,
        "{spikes} spikes: too quiet to test the marks"
    );
    assert!(a == b, "outputs differ with and without the ring's marks");
    assert!(sa == sb, "states differ with and without the ring's marks");
}

#[test]
fn one_and_two_threads_give_identical_output() {
    let (_, net) = paper();
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let sized = |um: &str| {
        let scene = scene_with(&[&format!("dish.size_um={um}")]);
        let c = build(scene.clone()).culture;
        Network::from_culture(&c, &scene).unwrap()
    };
    // With two threads the helper draws the noise ahead up to 16 384 neurons (the paper's
    // culture and `mid`), and above that `integrate` splits each step between the calling
    // thread and the helper (`big`).
    let (mid, big) = (sized("5010"), sized("7700"));
    assert!(
        (4096..=16_384).contains(&mid.neurons()),
        "{}",
        mid.neurons()
    );
    assert!(big.neurons() > 16_384, "{}", big.neurons());
    for net in [net, mid, big] {
        let one = pool(1).install(|| {
            let mut e = CpuEngine::new(net.clone(), 1 << 20);
            (run(&mut e, 300, 100, &quiet), e.save_state().unwrap())
        });
        let two = pool(2).install(|| {
            let mut e = CpuEngine::new(net.clone(), 1 << 20);
            (run(&mut e, 300, 100, &quiet), e.save_state().unwrap())
        });
        assert!(
            one == two,
            "1 and 2 threads differ ({} neurons)",
            net.neurons()
        );
    }
}

#[test]
fn same_seed_same_output_other_seed_other_output() {
    let (_, net) = paper();
    let mut a = CpuEngine::new(net.clone(), 1 << 20);
    let mut b = CpuEngine::new(net.clone(), 1 << 20);
    assert_eq!(run(&mut a, 500, 100, &quiet), run(&mut b, 500, 100, &quiet));
    let scene = scene_with(&["run.seed=2"]);
    let c2 = build(scene.clone()).culture;
    let mut c = CpuEngine::new(Network::from_culture(&c2, &scene).unwrap(), 1 << 20);
    let mut a2 = CpuEngine::new(net, 1 << 20);
    assert_ne!(
        run(&mut a2, 500, 100, &quiet),
        run(&mut c, 500, 100, &quiet)
    );
}

#[test]
fn batch_size_does_not_change_the_result() {
    let (_, net) = paper();
    let flatten = |v: Vec<BatchOutput>| {
        let mut spikes = Vec::new();
        let mut readout = Vec::new();
        for o in v {
            spikes.extend(o.spikes.iter().map(|&(s, i)| (o.first_step + s as u64, i)));
            readout.extend(o.readout);
        }
        (spikes, readout)
    };
    let mut a = CpuEngine::new(net.clone(), 1 << 20);
    let mut b = CpuEngine::new(net, 1 << 20);
    assert!(flatten(run(&mut a, 300, 100, &quiet)) == flatten(run(&mut b, 300, 7, &quiet)));
}

#[test]
fn save_and_restore_resume_exactly() {
    let (_, net) = paper();
    let mut a = CpuEngine::new(net.clone(), 1 << 20);
    run(&mut a, 251, 50, &quiet);
    let saved = a.save_state().unwrap();
    let cont = run(&mut a, 200, 50, &quiet);
    let mut b = CpuEngine::new(net, 1 << 20);
    b.restore_state(&saved).unwrap();
    assert_eq!(b.step(), 251);
    // Restored at an odd step: the noise pair is redrawn, the output is the same.
    assert_eq!(run(&mut b, 200, 50, &quiet), cont);
}

#[test]
fn unstimulated_culture_fires_sparsely() {
    let (_, net) = paper();
    let n = net.neurons() as f64;
    let mut e = CpuEngine::new(net, 1 << 20);
    let out = run(&mut e, 20_000, 100, &quiet);
    let spikes: u64 = out.iter().map(|o| o.spikes_total()).sum();
    let rate = spikes as f64 / (n * 20.0);
    // A mature culture's mean rate (README, "Validation").
    assert!((0.1..5.0).contains(&rate), "mean rate {rate} Hz");
    assert!(out.iter().all(|o| o.faults == 0));
}

#[test]
fn stimulating_the_left_pads_evokes_spikes_near_them() {
    // Peri-stimulus response: the probability that a neuron within half a pad radius of a
    // stimulated pad fires within 10 ms after a pulse, against the same window before it.
    let (c, net) = paper();
    let left: Vec<usize> = c
        .array
        .pads(&culturesim::scene::PadSet::Named("left".into()), "k")
        .unwrap();
    let right: Vec<usize> = c
        .array
        .pads(&culturesim::scene::PadSet::Named("right".into()), "k")
        .unwrap();
    let near = |pads: &[usize]| {
        let mut v = vec![false; net.neurons()];
        for e in net.stim_entries.iter().filter(|e| e.weight >= 0.5) {
            if pads.contains(&(e.pad as usize)) {
                v[e.neuron as usize] = true;
            }
        }
        v
    };
    let (near_left, near_right) = (near(&left), near(&right));
    let left_mask: Vec<bool> = (0..net.pads()).map(|p| left.contains(&p)).collect();
    let stim = move |t: u64, p: usize| {
        if t >= 1000 && t.is_multiple_of(100) && left_mask[p] {
            30.0
        } else {
            0.0
        }
    };
    let mut e = CpuEngine::new(net.clone(), 1 << 20);
    let out = run(&mut e, 6000, 100, &stim);
    let (mut after_l, mut before_l, mut after_r) = (0u64, 0u64, 0u64);
    for o in &out {
        for &(s, i) in &o.spikes {
            let t = o.first_step + s as u64;
            if t < 1100 {
                continue;
            }
            let phase = t % 100;
            let i = i as usize;
            if phase < 10 {
                after_l += near_left[i] as u64;
                after_r += near_right[i] as u64;
            } else if phase >= 90 {
                before_l += near_left[i] as u64;
            }
        }
    }
    let n_left = near_left.iter().filter(|&&b| b).count() as f64;
    let n_right = near_right.iter().filter(|&&b| b).count() as f64;
    let pulses = 49.0;
    let p_after = after_l as f64 / (n_left * pulses);
    let p_before = before_l as f64 / (n_left * pulses);
    let p_right = after_r as f64 / (n_right * pulses);
    eprintln!(
        "near left: P(spike ≤ 10 ms after a pulse) {p_after:.3}, before {p_before:.3}; near right {p_right:.3}"
    );
    assert!(p_after > 0.3, "weak evoked response: {p_after}");
    assert!(
        p_after > 5.0 * p_before.max(0.01),
        "{p_after} vs {p_before}"
    );
    assert!(
        p_after > 5.0 * p_right.max(0.01),
        "right side responds too: {p_right}"
    );
}

#[test]
fn a_pads_readout_reflects_only_neurons_within_its_radius() {
    let (c, net) = paper();
    let radius = c.array.radius_um;
    for (p, e) in c.array.electrodes.iter().enumerate() {
        let entries =
            &net.readout_entries[net.readout_ptr[p] as usize..net.readout_ptr[p + 1] as usize];
        for r in entries {
            let i = r.neuron as usize;
            let d = ((c.cells.pos_um[i].x - e.pos_um.x).powi(2)
                + (c.cells.pos_um[i].y - e.pos_um.y).powi(2))
            .sqrt();
            assert!(d <= radius, "pad {} senses a neuron {d} µm away", e.name);
            assert!((r.weight - (1.0 - d / radius)).abs() < 1e-5);
        }
        // Every neuron inside the radius (except exactly on it) is sensed.
        let inside = (0..c.cells.len())
            .filter(|&i| {
                ((c.cells.pos_um[i].x - e.pos_um.x).powi(2)
                    + (c.cells.pos_um[i].y - e.pos_um.y).powi(2))
                .sqrt()
                    < radius
            })
            .count();
        if Some(p) != c.array.reference {
            assert_eq!(entries.len(), inside, "pad {}", e.name);
        } else {
            assert!(entries.is_empty(), "the reference pad senses nothing");
        }
    }
    // Driving one neuron far from pad 0 leaves pad 0's signal unchanged.
    let p0 = 0usize;
    let e0 = &c.array.electrodes[p0];
    let far = (0..c.cells.len())
        .find(|&i| {
            ((c.cells.pos_um[i].x - e0.pos_um.x).powi(2)
                + (c.cells.pos_um[i].y - e0.pos_um.y).powi(2))
            .sqrt()
                > 3.0 * radius + 200.0
        })
        .unwrap();
    let mut quiet_net = net.clone();
    for n in &mut quiet_net.neurons {
        n.noise_scale = 0.0;
    }
    let mut driven = quiet_net.clone();
    driven.stim_entries = vec![culturesim::engine::StimEntry {
        neuron: far as u32,
        pad: 1,
        weight: 1.0,
        _pad: 0,
    }];
    // Cut the driven neuron's synapses so only its own voltage could leak into pad 0.
    let row = driven.row_ptr[far] as usize..driven.row_ptr[far + 1] as usize;
    for k in row {
        driven.weights[k] = 0;
    }
    let stim = |_: u64, p: usize| if p == 1 { 20.0 } else { 0.0 };
    let mut a = CpuEngine::new(quiet_net, 1000);
    let mut b = CpuEngine::new(driven, 1000);
    let oa = run(&mut a, 200, 100, &quiet);
    let ob = run(&mut b, 200, 100, &stim);
    assert!(
        ob.iter().map(|o| o.spikes_total()).sum::<u64>() > 0,
        "the driven neuron never fired"
    );
    for (x, y) in oa.iter().zip(&ob) {
        for s in 0..x.steps {
            assert_eq!(x.pad_mv(s, p0), y.pad_mv(s, p0));
        }
    }
}

#[test]
fn run_writes_an_lvm_that_reads_back_with_the_same_values() {
    let dir = tempfile::tempdir().unwrap();
    let lvm = dir.path().join("run.lvm");
    let summary = dir.path().join("s.json");
    let o = culturesim(&[
        "run",
        "scenes/paper_left_right.toml",
        "--engine",
        "cpu",
        "--duration",
        "0.5",
        "--lvm",
        path_str(&lvm),
        "--summary",
        path_str(&summary),
        "--set",
        "readout.noise_mv_rms=0.5",
        "--set",
        "readout.mains_hz=60",
        "--set",
        "readout.mains_mv=0.2",
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    for key in [
        "engine",
        "adapter",
        "neurons",
        "synapses",
        "bio_seconds",
        "wall_seconds",
        "realtime_factor",
        "spikes_total",
        "mean_rate_hz",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}: {s}");
    }
    assert_eq!(s["engine"], "cpu");
    assert_eq!(s["bio_seconds"], 0.5);
    let data = culturesim::io::lvm::read_lvm(&lvm).unwrap();
    assert_eq!(
        data.channels,
        culturesim::culture::electrodes::mcs60_names()
    );
    assert_eq!(data.samples(), 500);
    assert!((data.delta_x - 0.001).abs() < 1e-12);
    // The reference electrode is flat; the others carry signal and noise.
    assert!(data.channel("15").unwrap().iter().all(|&v| v == 0.0));
    let ch = data.channel("44").unwrap();
    assert!(ch.iter().any(|&v| v != ch[0]));
    // Header per the reference: tags, X_Columns One, units.
    let text = std::fs::read_to_string(&lvm).unwrap();
    assert!(text.starts_with("LabVIEW Measurement\t\r\nWriter_Version\t2\r\n"));
    assert!(text.contains("X_Columns\tOne\r\n"));
    assert!(text.contains("\r\nX_Value\t12\t13\t"));
    // Same values as a second run of the same seed, written by the engine directly.
    let again = dir.path().join("again.lvm");
    let o = culturesim(&[
        "run",
        "scenes/paper_left_right.toml",
        "--engine",
        "cpu",
        "--duration",
        "0.5",
        "--lvm",
        path_str(&again),
        "--set",
        "readout.noise_mv_rms=0.5",
        "--set",
        "readout.mains_hz=60",
        "--set",
        "readout.mains_mv=0.2",
    ]);
    assert_eq!(code(&o), 0);
    assert_eq!(
        culturesim::io::lvm::read_lvm(&again).unwrap().columns,
        data.columns
    );
}

#[test]
fn run_rejects_bad_input() {
    assert_bad_input(
        &culturesim(&["run", "scenes/paper_left_right.toml", "--duration", "0"]),
        "--duration",
    );
    assert_bad_input(
        &culturesim(&["run", "scenes/paper_left_right.toml", "--engine", "tpu"]),
        "--engine",
    );
    assert_bad_input(
        &culturesim(&[
            "run",
            "scenes/paper_left_right.toml",
            "--culture",
            "/nonexistent.culture",
        ]),
        "nonexistent",
    );
    assert_bad_input(
        &culturesim(&[
            "run",
            "scenes/paper_left_right.toml",
            "--duration",
            "0.1",
            "--set",
            "stimulus.source=lvm",
            "--set",
            "stimulus.lvm_file=\"/nonexistent.lvm\"",
            "--set",
            "stimulus.lvm_channel=\"12\"",
        ]),
        "stimulus.lvm_file",
    );
}

#[test]
fn ctrl_c_leaves_a_valid_lvm_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let lvm = dir.path().join("int.lvm");
    let summary = dir.path().join("int.json");
    // Once rows are being spooled (the run is in its loop), interrupt.
    let out = interrupt_once_spooling(
        &[
            "run",
            "scenes/paper_left_right.toml",
            "--engine",
            "cpu",
            "--duration",
            "100000",
            "--lvm",
            path_str(&lvm),
            "--summary",
            path_str(&summary),
        ],
        std::time::Duration::ZERO,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(s["interrupted"], true);
    let steps = s["steps"].as_u64().unwrap();
    assert!(steps > 0 && steps < 100_000_000);
    let data = culturesim::io::lvm::read_lvm(&lvm).unwrap();
    assert_eq!(data.samples() as u64, steps);
    let text = std::fs::read_to_string(&lvm).unwrap();
    assert!(
        text.contains(&format!("Samples\t{steps}\t")),
        "header count"
    );
    // No spool or temporary files left: the summary, the LVM and its stimulation record.
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["int.json", "int.lvm", "int.stimulation.csv"],
        "{names:?}"
    );
    let record = std::fs::read_to_string(dir.path().join("int.stimulation.csv")).unwrap();
    assert!(
        record.starts_with("step,electrode,amplitude_mv\n"),
        "{record:.100}"
    );
}

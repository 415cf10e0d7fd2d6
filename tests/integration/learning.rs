//! Long-term plasticity (`[plasticity.stdp]`) on the CPU engine: off by default (the static
//! golden hashes in `regression` pin that nothing changes); on, the excitatory weights learn
//! within [0, w_max] and the inhibitory ones stay; the same bits on one thread and two, in any
//! batch size, and after a save and restore; the strict GPU engine learns the same bits.
//! Everything here is compared exactly (weights are integers).

use culturesim::engine::cpu::CpuEngine;
use culturesim::engine::{Engine, EngineError, Network};
use culturesim::scene::GpuFloat;

use crate::common::*;
use crate::parity::{gpu_engine, run};

/// The paper's uniform culture with these keys set.
fn net_with(sets: &[&str]) -> Network {
    let scene = scene_with(sets);
    let c = build(scene.clone()).culture;
    Network::from_culture(&c, &scene).unwrap()
}

fn plastic() -> Network {
    net_with(&["plasticity.stdp.enabled=true"])
}

/// Every 250 ms, 5 ms of 40 on every fourth pad: enough pairs to move weights in 1.5 s.
fn pulses(step: u64, pad: usize) -> f32 {
    if pad.is_multiple_of(4) && step % 250 < 5 {
        40.0
    } else {
        0.0
    }
}

fn learned(e: &mut CpuEngine) -> Vec<i32> {
    e.save_state().unwrap().plastic.expect("STDP state").weights
}

#[test]
fn stdp_is_off_by_default_and_on_by_its_key() {
    assert!(net_with(&[]).learning.is_none());
    let net = plastic();
    let l = net.learning.as_ref().expect("learning");
    // The plastic synapses are exactly those of the excitatory cells.
    let plastic_synapses: u32 = (0..net.neurons())
        .filter(|&i| net.excitatory[i])
        .map(|i| net.row_ptr[i + 1] - net.row_ptr[i])
        .sum();
    assert_eq!(l.in_syn.len() as u32, plastic_synapses);
    assert_eq!(l.w_max, 42 << 16);
}

#[test]
fn excitatory_weights_learn_within_bounds_and_inhibitory_ones_stay() {
    let net = plastic();
    let w_max = net.learning.as_ref().unwrap().w_max;
    let mut e = CpuEngine::new(net.clone(), 1 << 20);
    run(&mut e, 1500, 100, &pulses);
    let w = learned(&mut e);
    let (mut up, mut down) = (0, 0);
    for i in 0..net.neurons() {
        let row = net.row_ptr[i] as usize..net.row_ptr[i + 1] as usize;
        for (k, (&now, &grown)) in row
            .clone()
            .zip(w[row.clone()].iter().zip(&net.weights[row]))
        {
            if net.excitatory[i] {
                assert!((0..=w_max).contains(&now), "weight {k}: {now}");
                up += (now > grown) as usize;
                down += (now < grown) as usize;
            } else {
                assert_eq!(now, grown, "inhibitory weight {k} changed");
            }
        }
    }
    assert!(up > 100 && down > 100, "{up} potentiated, {down} depressed");
}

#[test]
fn learning_gives_the_same_bits_on_one_and_two_threads_and_any_batch() {
    let net = plastic();
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let go = |batch: usize| {
        let mut e = CpuEngine::new(net.clone(), 1 << 20);
        let outs = run(&mut e, 800, batch, &pulses);
        let spikes: Vec<_> = outs.into_iter().flat_map(|o| o.spike_counts).collect();
        (spikes, e.save_state().unwrap())
    };
    let one = pool(1).install(|| go(100));
    let two = pool(2).install(|| go(100));
    let odd = pool(2).install(|| go(37));
    assert!(one == two, "1 and 2 threads differ");
    assert!(one == odd, "batches of 100 and 37 steps differ");
}

#[test]
fn save_and_restore_resume_learning_exactly() {
    let net = plastic();
    let mut a = CpuEngine::new(net.clone(), 1 << 20);
    run(&mut a, 733, 100, &pulses);
    let saved = a.save_state().unwrap();
    let cont = run(&mut a, 600, 100, &pulses);
    let mut b = CpuEngine::new(net.clone(), 1 << 20);
    b.restore_state(&saved).unwrap();
    assert_eq!(run(&mut b, 600, 100, &pulses), cont);
    assert_eq!(learned(&mut a), learned(&mut b));
    // A state with STDP does not go into an engine without it.
    let mut static_engine = CpuEngine::new(net_with(&[]), 1 << 20);
    assert!(matches!(
        static_engine.restore_state(&saved),
        Err(EngineError::ForeignState)
    ));
}

/// The strict GPU engine learns what the CPU engine learns, bit for bit: every batch's spikes,
/// pad voltages and counts, and the final state with its learned weights, traces and arrival
/// queue (in canonical order). Both rules and pairings; scaling on a short period, so that
/// `learn_scale` runs several times. llvmpipe in CI.
#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn the_strict_gpu_learns_the_cpu_weights_bit_for_bit() {
    for sets in [
        &["plasticity.stdp.enabled=true"][..],
        &[
            "plasticity.stdp.enabled=true",
            "plasticity.stdp.rule=\"multiplicative\"",
            "plasticity.stdp.pairing=\"all_to_all\"",
            "plasticity.stdp.scaling=true",
            "plasticity.stdp.scaling_period_s=0.2",
            "plasticity.stdp.scaling_target_hz=2",
        ][..],
    ] {
        let net = net_with(sets);
        let mut cpu = CpuEngine::new(net.clone(), 1 << 20);
        let mut gpu = gpu_engine(net.clone(), GpuFloat::Strict, 100);
        let a = run(&mut cpu, 1000, 100, &pulses);
        let b = run(&mut gpu, 1000, 100, &pulses);
        assert!(a == b, "{sets:?}: the GPU's outputs differ from the CPU's");
        let (sa, sb) = (cpu.save_state().unwrap(), gpu.save_state().unwrap());
        let (pa, pb) = (sa.plastic.as_ref().unwrap(), sb.plastic.as_ref().unwrap());
        let changed = pa
            .weights
            .iter()
            .zip(&net.weights)
            .filter(|(x, y)| x != y)
            .count();
        assert!(changed > 100, "{sets:?}: only {changed} weights learned");
        assert!(pa == pb, "{sets:?}: the learned state differs");
        assert!(sa == sb, "{sets:?}: the saved states differ");
    }
}

/// A GPU state with STDP resumes on the GPU and on the CPU as the uninterrupted run goes on; a
/// CPU state resumes on the GPU.
#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn gpu_learning_saves_and_resumes_on_either_engine() {
    let net = plastic();
    let mut a = gpu_engine(net.clone(), GpuFloat::Strict, 100);
    run(&mut a, 733, 100, &pulses);
    let saved = a.save_state().unwrap();
    let cont = run(&mut a, 400, 100, &pulses);
    let end = a.save_state().unwrap();
    let mut b = gpu_engine(net.clone(), GpuFloat::Strict, 100);
    b.restore_state(&saved).unwrap();
    assert!(run(&mut b, 400, 100, &pulses) == cont, "GPU → GPU");
    assert!(b.save_state().unwrap() == end);
    let mut c = CpuEngine::new(net.clone(), 1 << 20);
    c.restore_state(&saved).unwrap();
    assert!(run(&mut c, 400, 100, &pulses) == cont, "GPU → CPU");
    let mut d = CpuEngine::new(net.clone(), 1 << 20);
    run(&mut d, 733, 100, &pulses);
    let mut e = gpu_engine(net.clone(), GpuFloat::Strict, 100);
    e.restore_state(&d.save_state().unwrap()).unwrap();
    assert!(run(&mut e, 400, 100, &pulses) == cont, "CPU → GPU");
}

/// A GPU batch of three cultures, two that learn (other seeds, other rules) and one that does
/// not: each culture's outputs and saved state are bit for bit its own CPU run's; a culture's
/// state goes back into the batch (the others' arrivals kept) and the batch goes on as before.
#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn each_learning_culture_of_a_gpu_batch_is_its_own_cpu_run() {
    use culturesim::engine::BatchOutput;
    use culturesim::engine::gpu::GpuBatch;
    let nets = vec![
        plastic(),
        net_with(&[]),
        net_with(&[
            "plasticity.stdp.enabled=true",
            "run.seed=2",
            "plasticity.stdp.rule=\"multiplicative\"",
            "plasticity.stdp.scaling=true",
            "plasticity.stdp.scaling_period_s=0.2",
        ]),
    ];
    let steps = 600;
    let mut batch = GpuBatch::new(nets.clone(), GpuFloat::Strict, 100, 1 << 20, false).unwrap();
    let amps = |net: &Network, first: u64, b: usize| -> Vec<f32> {
        let pads = net.pads();
        (0..b * pads)
            .map(|k| pulses(first + (k / pads) as u64, k % pads))
            .collect()
    };
    let mut got: Vec<Vec<BatchOutput>> = vec![Vec::new(); nets.len()];
    let mut saved = None;
    for s in 0..steps / 100 {
        let stims: Vec<Vec<f32>> = nets.iter().map(|n| amps(n, s as u64 * 100, 100)).collect();
        let refs: Vec<&[f32]> = stims.iter().map(|v| v.as_slice()).collect();
        let mut outs = vec![BatchOutput::default(); nets.len()];
        batch.step_cultures(&refs, 100, &mut outs).unwrap();
        for (g, o) in got.iter_mut().zip(outs) {
            g.push(o);
        }
        if s == 2 {
            saved = Some(batch.save_state(2).unwrap());
        }
    }
    for (c, net) in nets.iter().enumerate() {
        let mut cpu = CpuEngine::new(net.clone(), 1 << 20);
        let want = run(&mut cpu, steps, 100, &pulses);
        assert!(
            got[c] == want,
            "culture {c}: the batch's outputs differ from its CPU run"
        );
        let (a, b) = (cpu.save_state().unwrap(), batch.save_state(c).unwrap());
        assert_eq!(a.plastic.is_some(), net.learning.is_some(), "culture {c}");
        assert!(a == b, "culture {c}: the saved states differ");
    }
    // A fresh batch in which culture 2 was not stimulated (so learned otherwise) for 300
    // steps; its state saved at step 300 put back, every culture goes on as in the first batch.
    let mut again = GpuBatch::new(nets.clone(), GpuFloat::Strict, 100, 1 << 20, false).unwrap();
    for s in 0..3 {
        let mut stims: Vec<Vec<f32>> = nets.iter().map(|n| amps(n, s * 100, 100)).collect();
        stims[2].iter_mut().for_each(|a| *a = 0.0);
        let refs: Vec<&[f32]> = stims.iter().map(|v| v.as_slice()).collect();
        let mut outs = vec![BatchOutput::default(); nets.len()];
        again.step_cultures(&refs, 100, &mut outs).unwrap();
        if s == 2 {
            assert!(
                outs[2] != got[2][2],
                "the unstimulated culture did not diverge"
            );
        }
    }
    again.restore_state(2, saved.as_ref().unwrap()).unwrap();
    for s in 3..6 {
        let stims: Vec<Vec<f32>> = nets.iter().map(|n| amps(n, s * 100, 100)).collect();
        let refs: Vec<&[f32]> = stims.iter().map(|v| v.as_slice()).collect();
        let mut outs = vec![BatchOutput::default(); nets.len()];
        again.step_cultures(&refs, 100, &mut outs).unwrap();
        for (c, o) in outs.into_iter().enumerate() {
            assert!(
                o == got[c][s as usize],
                "culture {c}, batch {s} after the restore"
            );
        }
    }
}

/// `run --save-culture FILE` writes the culture with the weights the run learned: the network
/// of that file has exactly the learned weights of the same run done here on the CPU engine
/// (any batch size gives the same bits), and `--culture FILE` runs from them. A run without
/// STDP saves the culture it ran.
#[test]
fn a_saved_culture_holds_the_learned_weights_and_resumes_from_them() {
    use culturesim::scene::LoadedScene;
    use culturesim::stimulus::Stimulus;
    let dir = tempfile::tempdir().unwrap();
    let trained = dir.path().join("trained.culture");
    let scene = uniform_scene_path();
    let set = ["--set", "plasticity.stdp.enabled=true"];
    let mut args = vec![path_str(&scene), "--engine", "cpu", "--duration", "6"];
    args.extend(set);
    args.extend(["--save-culture", path_str(&trained), "--summary"]);
    let summary = dir.path().join("s.json");
    args.push(path_str(&summary));
    let o = culturesim(&[&["run"], &args[..]].concat());
    assert_eq!(code(&o), 0, "{}", stderr(&o));

    let loaded = LoadedScene::from_scene(scene_with(&["plasticity.stdp.enabled=true"]));
    let c = build(loaded.scene.clone()).culture;
    let net = Network::from_culture(&c, &loaded.scene).unwrap();
    let stimulus = Stimulus::from_scene(&loaded, &c.array).unwrap();
    let mut e = CpuEngine::new(net.clone(), 1 << 20);
    let mut amps = Vec::new();
    let mut out = culturesim::engine::BatchOutput::default();
    while e.step() < 6000 {
        stimulus.fill(e.step(), 500, &mut amps);
        e.step_batch(&amps, 500, &mut out).unwrap();
    }
    let want = learned(&mut e);
    let changed = want
        .iter()
        .zip(&net.weights)
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > 1000, "only {changed} weights learned");

    let saved = culturesim::culture::file::load(&trained).unwrap();
    let again = Network::from_culture(&saved, &loaded.scene).unwrap();
    assert!(
        again.weights == want,
        "the saved culture's weights are not the learned ones"
    );
    assert_eq!(again.syn, net.syn);

    // Resumed with --culture: it runs, from the learned weights (its summary says so).
    let resumed = dir.path().join("resumed.json");
    let mut args = vec![path_str(&scene), "--engine", "cpu", "--duration", "1"];
    args.extend(set);
    args.extend([
        "--culture",
        path_str(&trained),
        "--summary",
        path_str(&resumed),
    ]);
    let o = culturesim(&[&["run"], &args[..]].concat());
    assert_eq!(code(&o), 0, "{}", stderr(&o));

    // Without STDP the saved culture is the one that ran.
    let static_file = dir.path().join("static.culture");
    let o = culturesim(&[
        "run",
        path_str(&scene),
        "--engine",
        "cpu",
        "--duration",
        "1",
        "--save-culture",
        path_str(&static_file),
        "--summary",
        path_str(&dir.path().join("t.json")),
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let same = culturesim::culture::file::load(&static_file).unwrap();
    assert!(same.synapses.weight == build(scene_with(&[])).culture.synapses.weight);
}

/// `loop --save-culture FILE` writes the culture it ran, with the weights it learned: the
/// same cells and synapses, the inhibitory weights as grown, the excitatory ones within the
/// bound.
#[test]
fn the_loop_saves_its_culture_too() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("loop.culture");
    let scene = root().join("scenes/closed_loop_tracking.toml");
    let o = culturesim(&[
        "loop",
        path_str(&scene),
        "--fast",
        "--duration",
        "2",
        "--engine",
        "cpu",
        "--set",
        "plasticity.stdp.enabled=true",
        "--save-culture",
        path_str(&file),
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let saved = culturesim::culture::file::load(&file).unwrap();
    let loaded = culturesim::scene::load_scene(Some(&scene), &[], None).unwrap();
    let grown = build(loaded.scene.clone()).culture;
    assert_eq!(saved.synapses.target, grown.synapses.target);
    assert_eq!(saved.cells.kind, grown.cells.kind);
    let w_max = loaded.scene.plasticity.stdp.w_max as f32;
    for (k, (&w, &g)) in saved
        .synapses
        .weight
        .iter()
        .zip(&grown.synapses.weight)
        .enumerate()
    {
        if g < 0.0 {
            assert_eq!(w, g, "inhibitory weight {k}");
        } else if w != g {
            assert!((0.0..=w_max).contains(&w), "weight {k}: {w}");
        }
    }
}

/// Homeostatic scaling alone (no pair changes): cells far below a high target have every
/// plastic input scaled up, far above a low one down; the inhibitory weights stay.
#[test]
fn scaling_moves_every_plastic_input_toward_the_target() {
    let go = |target: &str| {
        let t = format!("plasticity.stdp.scaling_target_hz={target}");
        let net = net_with(&[
            "plasticity.stdp.enabled=true",
            "plasticity.stdp.a_plus=0",
            "plasticity.stdp.a_minus=0",
            "plasticity.stdp.scaling=true",
            "plasticity.stdp.scaling_period_s=0.1",
            &t,
        ]);
        let mut e = CpuEngine::new(net.clone(), 1 << 20);
        run(&mut e, 1000, 100, &pulses);
        let w = learned(&mut e);
        let sum = |ws: &[i32]| -> i64 {
            (0..net.neurons())
                .filter(|&i| net.excitatory[i])
                .flat_map(|i| net.row_ptr[i] as usize..net.row_ptr[i + 1] as usize)
                .map(|k| ws[k] as i64)
                .sum()
        };
        let inhibitory_same = (0..net.neurons())
            .filter(|&i| !net.excitatory[i])
            .flat_map(|i| net.row_ptr[i] as usize..net.row_ptr[i + 1] as usize)
            .all(|k| w[k] == net.weights[k]);
        assert!(inhibitory_same, "an inhibitory weight changed");
        (sum(&w), sum(&net.weights))
    };
    let (up, grown) = go("500");
    assert!(up > grown, "{up} vs {grown}");
    let (down, _) = go("0.01");
    assert!(down < grown, "{down} vs {grown}");
}

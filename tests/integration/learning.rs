//! Long-term plasticity (`[plasticity.stdp]`) on the CPU engine: off by default (the static
//! golden hashes in `regression` pin that nothing changes); on, the excitatory weights learn
//! within [0, w_max] and the inhibitory ones stay; the same bits on one thread and two, in any
//! batch size, and after a save and restore; the GPU engine refuses it (no WGSL `learn` yet).
//! Everything here is compared exactly (weights are integers).

use culturesim::engine::cpu::CpuEngine;
use culturesim::engine::gpu::GpuEngine;
use culturesim::engine::{Engine, EngineError, Network};
use culturesim::scene::GpuFloat;

use crate::common::*;
use crate::parity::run;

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

#[test]
fn the_gpu_engine_refuses_stdp_before_opening_a_device() {
    match GpuEngine::new(plastic(), GpuFloat::Strict, 100, 1 << 20) {
        Err(EngineError::LearningOnGpu) => {}
        Err(e) => panic!("another error: {e}"),
        Ok(_) => panic!("the GPU engine opened with STDP on"),
    }
}

//! Golden values of the paper's uniform scene (`scenes/paper_uniform.toml`, the default scene
//! until the shipped scenes took the aggregated layout) at seed 1: the culture (plating and
//! growth), and the simulation state after [`STATE_STEPS`] steps of it with the scene's stimulation (on the CPU
//! engine, and the same value from the GPU engine in `strict` float mode). Re-mint a value only
//! in a commit whose message says why it changed (plating, growth, the model or the numeric
//! conventions changed on purpose); an unexplained change is a bug.

use culturesim::culture::stats::stats;
use culturesim::engine::cpu::CpuEngine;
use culturesim::engine::{BatchOutput, Engine, Network};
use culturesim::scene::{GpuFloat, LoadedScene};
use culturesim::stimulus::Stimulus;

use crate::common::*;
use crate::parity::gpu_engine;

#[test]
fn default_scene_seed_1_is_pinned() {
    let c = build(scene_with(&[])).culture;
    let st = stats(&c);
    let digest = {
        let mut h = crc32fast::Hasher::new();
        let pos = &c.cells.pos_um;
        for v in pos
            .iter()
            .map(|p| p.x)
            .chain(pos.iter().map(|p| p.y))
            .chain(c.synapses.weight.iter().copied())
        {
            h.update(&v.to_le_bytes());
        }
        for v in c.synapses.row_ptr.iter().chain(&c.synapses.target) {
            h.update(&v.to_le_bytes());
        }
        for v in &c.synapses.delay_ms {
            h.update(&v.to_le_bytes());
        }
        h.finalize()
    };
    let got = (
        st.cells_plated,
        st.cells_alive,
        st.excitatory,
        st.synapses,
        digest,
    );
    assert_eq!(got, GOLDEN, "the uniform scene at seed 1 changed: {got:?}");
}

const GOLDEN: (u64, usize, usize, usize, u32) = (6278, 2951, 2328, 65276, 3778426518);

/// Steps of the state hash: the scene's unstimulated first 5 s and the first second of left
/// pulses, so `inject` is in it.
const STATE_STEPS: usize = 6000;
const STATE_BATCH: usize = 100;
/// CRC-32 of every batch's raster and pad readout and of the saved state after
/// [`STATE_STEPS`] steps (see [`state_hash`]).
const GOLDEN_STATE: u32 = 0x477e_3d12;

/// The uniform scene's network and its stimulus, as the `run` command builds them.
fn scene_network_and_stimulus() -> (Network, Stimulus) {
    scene_network_and_stimulus_with(&[])
}

/// As [`scene_network_and_stimulus`], with these keys set.
fn scene_network_and_stimulus_with(sets: &[&str]) -> (Network, Stimulus) {
    let loaded = LoadedScene::from_scene(scene_with(sets));
    let c = build(loaded.scene.clone()).culture;
    let net = Network::from_culture(&c, &loaded.scene).expect("network");
    let stimulus = Stimulus::from_scene(&loaded, &c.array).expect("stimulus");
    (net, stimulus)
}

/// Run [`STATE_STEPS`] steps with the scene's stimulation and hash, in order: each batch's
/// spikes (batch step, neuron) and pad voltages (fixed point), then the saved state (step; v,
/// u, v_out and the slow state as bits; the last spikes; the ring; where the network learns,
/// the learned weights).
fn state_hash(engine: &mut dyn Engine, stimulus: &Stimulus) -> u32 {
    let mut h = crc32fast::Hasher::new();
    let mut amps = Vec::new();
    let mut out = BatchOutput::default();
    let mut done = 0;
    while done < STATE_STEPS {
        let steps = STATE_BATCH.min(STATE_STEPS - done);
        stimulus.fill(engine.step(), steps, &mut amps);
        engine.step_batch(&amps, steps, &mut out).expect("batch");
        assert_eq!(out.raster_dropped, 0, "the raster overflowed");
        for &(s, i) in &out.spikes {
            h.update(&s.to_le_bytes());
            h.update(&i.to_le_bytes());
        }
        for v in &out.readout {
            h.update(&v.to_le_bytes());
        }
        done += steps;
    }
    let state = engine.save_state().expect("state");
    h.update(&state.step.to_le_bytes());
    for x in state
        .v
        .iter()
        .chain(&state.u)
        .chain(&state.v_out)
        .chain(&state.slow)
    {
        h.update(&x.to_bits().to_le_bytes());
    }
    for s in &state.last_spike {
        h.update(&s.to_le_bytes());
    }
    for r in &state.ring {
        h.update(&r.to_le_bytes());
    }
    if let Some(p) = &state.plastic {
        for w in &p.weights {
            h.update(&w.to_le_bytes());
        }
    }
    h.finalize()
}

#[test]
fn default_scene_state_after_6000_steps_is_pinned() {
    let (net, stimulus) = scene_network_and_stimulus();
    let mut cpu = CpuEngine::new(net, 1 << 20);
    let got = state_hash(&mut cpu, &stimulus);
    assert_eq!(
        got, GOLDEN_STATE,
        "CPU state hash after {STATE_STEPS} steps: got {got:#010x}, pinned {GOLDEN_STATE:#010x}"
    );
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn strict_gpu_gives_the_pinned_state_hash() {
    let (net, stimulus) = scene_network_and_stimulus();
    let mut gpu = gpu_engine(net.clone(), GpuFloat::Strict, STATE_BATCH);
    let got = state_hash(&mut gpu, &stimulus);
    let cpu = state_hash(&mut CpuEngine::new(net, 1 << 20), &stimulus);
    assert!(
        got == GOLDEN_STATE && cpu == GOLDEN_STATE,
        "state hash after {STATE_STEPS} steps: strict GPU ({}) {got:#010x}, CPU {cpu:#010x}, \
         pinned {GOLDEN_STATE:#010x}",
        gpu.adapter()
    );
}

/// The state hash of [`STATE_STEPS`] steps of the uniform scene with STDP on
/// (`plasticity.stdp.enabled = true`, every other STDP key at its default), learned weights
/// included; minted when STDP was added on the CPU engine, and the strict GPU engine's since
/// its learn kernels.
const GOLDEN_PLASTIC_STATE: u32 = 0x0baf_a07d;

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn strict_gpu_gives_the_pinned_plastic_state_hash() {
    let (net, stimulus) = scene_network_and_stimulus_with(&["plasticity.stdp.enabled=true"]);
    let mut gpu = gpu_engine(net, GpuFloat::Strict, STATE_BATCH);
    let got = state_hash(&mut gpu, &stimulus);
    assert_eq!(
        got,
        GOLDEN_PLASTIC_STATE,
        "plastic state hash after {STATE_STEPS} steps: strict GPU ({}) {got:#010x}, pinned \
         {GOLDEN_PLASTIC_STATE:#010x}",
        gpu.adapter()
    );
}

#[test]
fn plastic_scene_state_after_6000_steps_is_pinned() {
    let (net, stimulus) = scene_network_and_stimulus_with(&["plasticity.stdp.enabled=true"]);
    let mut cpu = CpuEngine::new(net, 1 << 20);
    let got = state_hash(&mut cpu, &stimulus);
    let state = cpu.save_state().expect("state");
    let learned = state.plastic.expect("a plastic state");
    let grown = &cpu.network().weights;
    let changed = learned
        .weights
        .iter()
        .zip(grown)
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > 1000, "only {changed} weights changed");
    assert_eq!(
        got, GOLDEN_PLASTIC_STATE,
        "plastic CPU state hash after {STATE_STEPS} steps: got {got:#010x}, pinned \
         {GOLDEN_PLASTIC_STATE:#010x}"
    );
}

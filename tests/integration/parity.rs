//! Parity of the CPU and GPU engines, on the software Vulkan adapter (llvmpipe) that CI
//! installs. What is pinned:
//! - `strict` GPU float mode (SPIR-V with NoContraction) vs the CPU engine: pad voltages, spike
//!   rasters, spike counts and the final state are identical, bit for bit, for isolated neurons
//!   and for the paper-size network with noise and stimulation.
//! - the CPU engine with 1 and 2 threads: identical output.
//! - the same seed twice: identical output.
//! - the closed loop (`loop --fast`) on both engines: its whole summary, in `sessions`.
//! - `relaxed` GPU float mode: reported, not pinned (the driver may fuse multiply-adds).
//!
//! GPU tests run where the build found a Vulkan driver (an ICD manifest, or
//! `VK_ICD_FILENAMES` / `VK_DRIVER_FILES`) or `CULTURESIM_REQUIRE_GPU` was set (by `.ci/run`):
//! `build.rs` then sets `cfg(gpu_tests)`, and a GPU engine that fails to open fails the test.
//! Without it they are reported ignored, with the reason, never passed silently.

use culturesim::engine::cpu::CpuEngine;
use culturesim::engine::gpu::GpuEngine;
use culturesim::engine::{BatchOutput, Engine, Network};
use culturesim::scene::GpuFloat;

use crate::common::*;

/// A GPU engine; failing to open one fails the test (GPU tests run only under
/// `cfg(gpu_tests)`, where the build found a driver or was promised one).
pub fn gpu_engine(net: Network, mode: GpuFloat, batch: usize) -> GpuEngine {
    GpuEngine::new(net, mode, batch, 1 << 20).unwrap_or_else(|e| {
        panic!("a Vulkan driver was found at build time, but the GPU engine failed: {e}")
    })
}

/// Run `steps` steps in batches of `batch` with stimulation `stim(step, pad)`.
pub fn run(
    engine: &mut dyn Engine,
    steps: usize,
    batch: usize,
    stim: &dyn Fn(u64, usize) -> f32,
) -> Vec<BatchOutput> {
    let pads = engine.network().pads();
    let mut outs = Vec::new();
    let mut done = 0;
    while done < steps {
        let b = batch.min(steps - done);
        let first = engine.step();
        let amps: Vec<f32> = (0..b * pads)
            .map(|k| stim(first + (k / pads) as u64, k % pads))
            .collect();
        let mut out = BatchOutput::default();
        engine.step_batch(&amps, b, &mut out).expect("batch");
        outs.push(out);
        done += b;
    }
    outs
}

fn paper_network() -> Network {
    let c = build(scene_with(&[])).culture;
    Network::from_culture(&c, &scene_with(&[])).unwrap()
}

/// Left pads pulsed at 10 Hz, 1 ms, 30 mV from step 200.
fn left_pulses(net: &Network) -> impl Fn(u64, usize) -> f32 + use<> {
    let left: Vec<bool> = net
        .pad_names
        .iter()
        .map(|n| n.as_bytes()[0] <= b'4' && n != "15")
        .collect();
    move |t, p| {
        if t >= 200 && t.is_multiple_of(100) && left[p] {
            30.0
        } else {
            0.0
        }
    }
}

fn first_difference(a: &[BatchOutput], b: &[BatchOutput]) -> Option<String> {
    for (x, y) in a.iter().zip(b) {
        if x.spike_counts != y.spike_counts {
            let s = x
                .spike_counts
                .iter()
                .zip(&y.spike_counts)
                .position(|(p, q)| p != q)
                .unwrap();
            return Some(format!(
                "spike counts differ first at step {}: {} vs {}",
                x.first_step + s as u64,
                x.spike_counts[s],
                y.spike_counts[s]
            ));
        }
        if x.spikes != y.spikes {
            return Some(format!(
                "rasters differ in the batch at step {}",
                x.first_step
            ));
        }
        if let Some(k) = x.readout.iter().zip(&y.readout).position(|(p, q)| p != q) {
            return Some(format!(
                "pad voltages differ first at step {} pad {}: {} vs {}",
                x.first_step + (k / x.pads) as u64,
                k % x.pads,
                x.readout[k],
                y.readout[k]
            ));
        }
    }
    None
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn strict_gpu_matches_cpu_bit_for_bit_on_the_paper_network() {
    let net = paper_network();
    let stim = left_pulses(&net);
    let mut gpu = gpu_engine(net.clone(), GpuFloat::Strict, 100);
    let mut cpu = CpuEngine::new(net, 1 << 20);
    let a = run(&mut cpu, 1000, 100, &stim);
    let b = run(&mut gpu, 1000, 100, &stim);
    let spikes: u64 = a.iter().map(|o| o.spikes_total()).sum();
    assert!(spikes > 1000, "too quiet to test: {spikes} spikes");
    if let Some(d) = first_difference(&a, &b) {
        panic!("strict GPU ({}) differs from CPU: {d}", gpu.adapter());
    }
    assert_eq!(cpu.save_state().unwrap(), gpu.save_state().unwrap());
}

/// Every slow mechanism at once, with drugs changing during the run: bursting and tonic
/// pacemakers (bias currents), adaptation with per-cell jitter, the NMDA-like current,
/// Tsodyks–Markram on every class, and bicuculline, CNQX, APV and a partial TTX block washing
/// in and out (so the gains, the sodium-block branch included, change from step to step).
#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn strict_gpu_matches_cpu_with_every_mechanism_and_drug() {
    let text = r#"
[neurons]
pacemaker_fraction = 0.05
pacemaker = "tonic"
pacemaker_bias = 4.0
[pharmacology]
bicuculline_um = 1.0
[[pharmacology.applications]]
drug = "ttx"
concentration = 8.0
start_s = 0.3
wash_in_s = 0.2
[[pharmacology.applications]]
drug = "ttx"
concentration = 0.0
start_s = 0.6
wash_in_s = 0.1
[[pharmacology.applications]]
drug = "cnqx"
concentration = 0.2
start_s = 0.2
wash_in_s = 0.5
[[pharmacology.applications]]
drug = "apv"
concentration = 5.0
start_s = 0.4
"#;
    for pacemaker in ["tonic", "bursting"] {
        let mut scene = culturesim::scene::parse_scene_text(text, "test", &[], None).unwrap();
        if pacemaker == "bursting" {
            scene.neurons.pacemaker = culturesim::scene::Pacemaker::Bursting;
        }
        let c = build(scene.clone()).culture;
        let net = Network::from_culture(&c, &scene).unwrap();
        assert!(net.neurons.iter().any(|p| p.bias != 0.0), "no pacemakers");
        let stim = left_pulses(&net);
        let mut gpu = gpu_engine(net.clone(), GpuFloat::Strict, 100);
        let mut cpu = CpuEngine::new(net, 1 << 20);
        let a = run(&mut cpu, 1000, 100, &stim);
        let b = run(&mut gpu, 1000, 100, &stim);
        let spikes: u64 = a.iter().map(|o| o.spikes_total()).sum();
        assert!(
            spikes > 1000,
            "{pacemaker}: too quiet to test: {spikes} spikes"
        );
        if let Some(d) = first_difference(&a, &b) {
            panic!(
                "{pacemaker}: strict GPU ({}) differs from CPU: {d}",
                gpu.adapter()
            );
        }
        assert_eq!(
            cpu.save_state().unwrap(),
            gpu.save_state().unwrap(),
            "{pacemaker}"
        );
    }
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn strict_gpu_flushes_subnormal_slow_currents_as_the_cpu_does() {
    // Every neuron's slow currents at the edge of the normal range (one decay step takes them
    // below it) or already subnormal: both engines flush them to 0 and stay identical.
    let net = paper_network();
    let n = net.neurons();
    let mut cpu = CpuEngine::new(net.clone(), 1 << 20);
    let mut state = cpu.save_state().unwrap();
    for i in 0..n {
        let (adapt, nmda) = match i % 3 {
            0 => (1.175_6e-38, 1.18e-38),
            1 => (1e-41, 1e-41),
            _ => (1e-30, 1e-30),
        };
        state.slow[i] = adapt;
        state.slow[n + i] = nmda;
    }
    cpu.restore_state(&state).unwrap();
    let mut gpu = gpu_engine(net, GpuFloat::Strict, 10);
    gpu.restore_state(&state).unwrap();
    let quiet = |_: u64, _: usize| 0.0;
    let a = run(&mut cpu, 20, 10, &quiet);
    let b = run(&mut gpu, 20, 10, &quiet);
    if let Some(d) = first_difference(&a, &b) {
        panic!("strict GPU ({}) differs from CPU: {d}", gpu.adapter());
    }
    let (sc, sg) = (cpu.save_state().unwrap(), gpu.save_state().unwrap());
    assert_eq!(sc, sg);
    let sub = sc.slow[..2 * n].iter().filter(|x| x.is_subnormal()).count();
    assert_eq!(sub, 0, "subnormal slow currents left");
    // The 1e-30 ones decayed but stayed (normal numbers are not touched).
    assert!(sc.slow[2] > 0.0 && sc.slow[n + 2] >= 0.0, "{}", sc.slow[2]);
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn relaxed_gpu_is_reported() {
    let net = paper_network();
    let stim = left_pulses(&net);
    let mut gpu = gpu_engine(net.clone(), GpuFloat::Relaxed, 100);
    let mut cpu = CpuEngine::new(net, 1 << 20);
    let a = run(&mut cpu, 1000, 100, &stim);
    let b = run(&mut gpu, 1000, 100, &stim);
    let sa: u64 = a.iter().map(|o| o.spikes_total()).sum();
    let sb: u64 = b.iter().map(|o| o.spikes_total()).sum();
    eprintln!(
        "relaxed GPU vs CPU over 1000 steps: {:?}; spikes {sb} vs {sa}",
        first_difference(&a, &b)
    );
    // Statistics still agree.
    assert!((sa as f64 - sb as f64).abs() < 0.1 * sa as f64);
}

/// Fails the test unless the GPU engine opens here (before a CLI run on `--engine gpu`, so the
/// failure names the engine rather than an exit code).
fn assert_gpu_opens() {
    gpu_engine(
        culturesim::engine::single::single_network(culturesim::engine::single::SingleType::Lif),
        GpuFloat::Strict,
        10,
    );
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn run_on_gpu_writes_the_same_lvm_as_on_cpu() {
    assert_gpu_opens();
    let dir = tempfile::tempdir().unwrap();
    let mut data = Vec::new();
    for engine in ["cpu", "gpu"] {
        let lvm = dir.path().join(format!("{engine}.lvm"));
        let o = culturesim(&[
            "run",
            "scenes/paper_left_right.toml",
            "--engine",
            engine,
            "--duration",
            "6",
            "--lvm",
            path_str(&lvm),
            "--set",
            "readout.noise_mv_rms=0.3",
        ]);
        assert_eq!(code(&o), 0, "{engine}: {}", stderr(&o));
        let s: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        assert_eq!(s["engine"], engine);
        data.push((
            culturesim::io::lvm::read_lvm(&lvm).unwrap(),
            s["spikes_total"].clone(),
        ));
    }
    // 6 s covers the first left-stimulation second (from 5 s).
    assert_eq!(data[0].1, data[1].1, "spike totals differ");
    assert!(
        data[0].0.columns == data[1].0.columns,
        "LVM data differ between engines"
    );
}

#[test]
fn devices_lists_the_adapter() {
    let o = culturesim(&["devices", "--json"]);
    let v = json_of(&o);
    let list = v.as_array().unwrap();
    // Where the build found a driver, it must be listed; elsewhere an empty list is the answer.
    if cfg!(gpu_tests) || std::env::var_os("CULTURESIM_REQUIRE_GPU").is_some() {
        assert!(!list.is_empty(), "no adapters listed");
        assert!(list.iter().any(|a| a["passthrough_shaders"] == true));
    }
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn large_rasters_come_back_whole() {
    // Every pad driven hard every step: far more spikes per batch than the raster entries that
    // return with the batch (65 536), so the second copy is exercised.
    let mut net = paper_network();
    net.stim_entries = (0..net.neurons() as u32)
        .map(|i| culturesim::engine::StimEntry {
            neuron: i,
            pad: 0,
            weight: 1.0,
            _pad: 0,
        })
        .collect();
    let stim = |_: u64, p: usize| if p == 0 { 20.0 } else { 0.0 };
    let mut gpu = gpu_engine(net.clone(), GpuFloat::Strict, 500);
    let mut cpu = CpuEngine::new(net, 1 << 20);
    let a = run(&mut cpu, 1000, 500, &stim);
    let b = run(&mut gpu, 1000, 500, &stim);
    assert!(a.iter().all(|o| o.raster_dropped == 0));
    assert!(
        a.iter().any(|o| o.spikes.len() > 65_536),
        "not enough spikes: {:?}",
        a.iter().map(|o| o.spikes.len()).collect::<Vec<_>>()
    );
    if let Some(d) = first_difference(&a, &b) {
        panic!("{d}");
    }
}

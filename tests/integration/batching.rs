//! GPU batches of cultures (`engine::gpu::GpuBatch`, the sweep file's `gpu_batch`): K cultures
//! stepped by one engine must each give exactly what their own single run gives — pad voltages,
//! spike counts, rasters and the saved state — whatever else shares the batch. The cultures here
//! differ in seed, size, neuron model, delays (so ring sizes), plasticity and drugs, and are
//! stimulated differently, so any leak between cultures or any culture-0 parameter used for all
//! would show.

use culturesim::engine::gpu::{GpuBatch, GpuEngine};
use culturesim::engine::{BatchOutput, Engine, Network};
use culturesim::scene::GpuFloat;

use crate::common::*;

/// Culture `c` of the test batches: each a different kind of culture.
fn culture(c: usize) -> Network {
    let seed = format!("run.seed={}", 21 + c);
    let mut sets = vec![seed.as_str(), "plating.density_per_mm2=500"];
    match c % 4 {
        1 => sets.extend([
            "plating.density_per_mm2=420",
            "pharmacology.bicuculline_um=2",
        ]),
        2 => sets.extend([
            "neurons.model=\"lif\"",
            "neurons.noise_exc=40",
            "neurons.noise_inh=40",
        ]),
        3 => sets.extend([
            "synapses.conduction_velocity_um_per_ms=40",
            "plasticity.ee.tau_rec_ms=300",
        ]),
        _ => {}
    }
    let scene = scene_with(&sets);
    let built = build(scene.clone());
    Network::from_culture(&built.culture, &scene).unwrap()
}

/// Culture `c`'s stimulus: pad `c % pads` and its neighbour pulsed every `50 + 10 c` steps.
fn stim(c: usize, pads: usize, t: u64, p: usize) -> f32 {
    let period = 50 + 10 * c as u64;
    if t >= 20 && t.is_multiple_of(period) && (p == c % pads || p == (c + 1) % pads) {
        60.0
    } else {
        0.0
    }
}

fn amps(c: usize, pads: usize, first: u64, steps: usize) -> Vec<f32> {
    (0..steps * pads)
        .map(|k| stim(c, pads, first + (k / pads) as u64, k % pads))
        .collect()
}

fn single_runs(nets: &[Network], steps: usize, batch: usize) -> Vec<(Vec<BatchOutput>, Vec<u8>)> {
    nets.iter()
        .enumerate()
        .map(|(c, net)| {
            let mut e = GpuEngine::new(net.clone(), GpuFloat::Strict, batch, 1 << 16)
                .unwrap_or_else(|e| panic!("GPU engine: {e}"));
            let pads = net.pads();
            let mut outs = Vec::new();
            while (e.step() as usize) < steps {
                let b = batch.min(steps - e.step() as usize);
                let mut out = BatchOutput::default();
                e.step_batch(&amps(c, pads, e.step(), b), b, &mut out)
                    .unwrap();
                outs.push(out);
            }
            let state = format!("{:?}", e.save_state().unwrap()).into_bytes();
            (outs, state)
        })
        .collect()
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn every_culture_of_a_gpu_batch_is_its_own_single_run() {
    let (steps, batch) = (1500, 100);
    let nets: Vec<Network> = (0..8).map(culture).collect();
    assert!(
        nets.iter().any(|n| n.ring_slots != nets[0].ring_slots),
        "the test cultures should need different ring sizes"
    );
    let alone = single_runs(&nets, steps, batch);
    let totals: Vec<u64> = alone
        .iter()
        .map(|(o, _)| o.iter().map(BatchOutput::spikes_total).sum())
        .collect();
    assert!(
        totals.iter().all(|&t| t > 50),
        "a culture is too quiet to test: spikes {totals:?}"
    );
    for k in [1usize, 3, 8] {
        let mut e = GpuBatch::new(nets[..k].to_vec(), GpuFloat::Strict, batch, 1 << 16, false)
            .unwrap_or_else(|e| panic!("GPU batch of {k}: {e}"));
        assert_eq!(e.cultures(), k);
        let mut outs = vec![vec![]; k];
        while (e.step() as usize) < steps {
            let b = batch.min(steps - e.step() as usize);
            let stims: Vec<Vec<f32>> = (0..k)
                .map(|c| amps(c, nets[c].pads(), e.step(), b))
                .collect();
            let refs: Vec<&[f32]> = stims.iter().map(Vec::as_slice).collect();
            let mut got = vec![BatchOutput::default(); k];
            e.step_cultures(&refs, b, &mut got).unwrap();
            for (c, o) in got.into_iter().enumerate() {
                outs[c].push(o);
            }
        }
        for c in 0..k {
            assert_eq!(
                outs[c], alone[c].0,
                "culture {c} of a batch of {k} differs from its own run"
            );
            let state = format!("{:?}", e.save_state(c).unwrap()).into_bytes();
            assert!(
                state == alone[c].1,
                "culture {c} of {k}: saved state differs"
            );
        }
    }
}

/// A state saved from one culture of a batch resumes alone exactly as the uninterrupted run goes
/// on; a batch at another step refuses it (its cultures step together).
#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn a_culture_saved_from_a_batch_resumes_alone() {
    let nets: Vec<Network> = (0..4).map(culture).collect();
    let mut e = GpuBatch::new(nets.clone(), GpuFloat::Strict, 100, 1 << 16, false).unwrap();
    let step = |e: &mut GpuBatch, outs: &mut Vec<BatchOutput>| {
        let stims: Vec<Vec<f32>> = (0..4)
            .map(|c| amps(c, nets[c].pads(), e.step(), 100))
            .collect();
        let refs: Vec<&[f32]> = stims.iter().map(Vec::as_slice).collect();
        e.step_cultures(&refs, 100, outs).unwrap();
    };
    let mut outs = vec![BatchOutput::default(); 4];
    for _ in 0..3 {
        step(&mut e, &mut outs);
    }
    // Culture 3 has the longest delays: its ring is mapped between slot counts.
    let saved = e.save_state(3).unwrap();
    step(&mut e, &mut outs);
    let want = outs[3].clone();
    let mut alone = GpuEngine::new(nets[3].clone(), GpuFloat::Strict, 100, 1 << 16).unwrap();
    alone.restore_state(&saved).unwrap();
    let mut got = BatchOutput::default();
    alone
        .step_batch(&amps(3, nets[3].pads(), 300, 100), 100, &mut got)
        .unwrap();
    assert_eq!(got, want, "resumed alone");
    let mut other = GpuBatch::new(
        vec![nets[0].clone(), nets[3].clone()],
        GpuFloat::Strict,
        100,
        1 << 16,
        false,
    )
    .unwrap();
    let err = other.restore_state(1, &saved).unwrap_err().to_string();
    assert!(err.contains("step 300"), "{err}");
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn a_batch_is_refused_plainly() {
    let nets: Vec<Network> = (0..2).map(culture).collect();
    let err = GpuBatch::new(vec![], GpuFloat::Strict, 10, 1024, false)
        .err()
        .expect("an empty batch")
        .to_string();
    assert!(err.contains("needs a culture"), "{err}");
    // A raster too large for any adapter's binding, for a batch: names gpu_batch.
    let err = GpuBatch::new(nets.clone(), GpuFloat::Strict, 10, u32::MAX, false)
        .err()
        .expect("too large")
        .to_string();
    assert!(
        err.contains("2 cultures") && err.contains("raster") && err.contains("gpu_batch"),
        "{err}"
    );
    let mut e = GpuBatch::new(nets, GpuFloat::Strict, 10, 1024, false).unwrap();
    let mut outs = vec![BatchOutput::default(); 2];
    let err = e
        .step_cultures(&[&[]], 1, &mut outs)
        .unwrap_err()
        .to_string();
    assert!(err.contains("2 cultures"), "{err}");
}

/// Every step of a run, flattened: (pad voltages, spike count, spikes) per global step, so runs
/// cut into different batch lengths compare.
fn per_step(outs: &[BatchOutput]) -> Vec<(u64, Vec<i32>, u32, Vec<u32>)> {
    let mut v = Vec::new();
    for o in outs {
        for s in 0..o.steps {
            let spikes = o
                .spikes
                .iter()
                .filter(|&&(b, _)| b as usize == s)
                .map(|&(_, i)| i)
                .collect();
            v.push((
                o.first_step + s as u64,
                o.readout[s * o.pads..(s + 1) * o.pads].to_vec(),
                o.spike_counts[s],
                spikes,
            ));
        }
    }
    v
}

/// Sessions on their own threads share one batch through lanes, each asking for batches of its
/// own length and stopping at its own time (one never joins): each gets its single run.
#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn sessions_sharing_a_batch_through_lanes_each_get_their_own_run() {
    use culturesim::engine::EngineOptions;
    use culturesim::engine::gpu::lanes;
    let nets: Vec<Network> = (0..3).map(culture).collect();
    // (batch length, total steps) per session; the fourth ticket is dropped unused.
    let plan = [(100usize, 700usize), (37, 500), (64, 900)];
    let alone = single_runs(&nets, 900, 100);
    let tickets = lanes::tickets(4, GpuFloat::Strict);
    let results: Vec<Vec<BatchOutput>> = std::thread::scope(|scope| {
        let handles: Vec<_> = tickets
            .into_iter()
            .enumerate()
            .map(|(c, ticket)| {
                let net = nets.get(c).cloned();
                scope.spawn(move || {
                    let Some(net) = net else {
                        drop(ticket);
                        return Vec::new();
                    };
                    let (batch, total) = plan[c];
                    let opts = EngineOptions {
                        choice: culturesim::scene::EngineChoice::Gpu,
                        gpu_float: GpuFloat::Strict,
                        batch_steps: batch,
                        raster_capacity: 1 << 16,
                        timing: false,
                    };
                    let pads = net.pads();
                    let mut lane = ticket.join(net, &opts).expect("lane");
                    let mut outs = Vec::new();
                    let mut done = 0;
                    while done < total {
                        let b = batch.min(total - done);
                        let mut out = BatchOutput::default();
                        lane.step_batch(&amps(c, pads, done as u64, b), b, &mut out)
                            .expect("lane batch");
                        assert_eq!(out.first_step, done as u64);
                        done += b;
                        outs.push(out);
                    }
                    outs
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for c in 0..3 {
        let want = per_step(&alone[c].0);
        let got = per_step(&results[c]);
        assert_eq!(got.len(), plan[c].1);
        assert!(
            got == want[..plan[c].1],
            "session {c} differs from its own run"
        );
    }
}

//! Criterion benchmarks of the CPU engine's kernels, one group per kernel (`inject`, `integrate`,
//! `deliver`, `readout`), at 1 k, 10 k and 100 k neurons (the paper scene's density on a larger
//! dish). `deliver` is given one spike per 150 neurons per step (about the culture's 6.7 Hz).
//! `CULTURESIM_BENCH_QUICK=1` keeps only 1 k.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use culturesim::culture;
use culturesim::engine::cpu::{self, IntegrateWork, NeuronSoa};
use culturesim::engine::{COUNTER_STEPS, Network, StepParams};

/// The step's parameters as the engines make them (unstimulated).
fn params(net: &Network, step: u32) -> StepParams {
    net.step_params(step as u64, 0, &[])
}
use culturesim::scene::{LoadedScene, load_scene};

fn sizes() -> Vec<usize> {
    if std::env::var_os("CULTURESIM_BENCH_QUICK").is_some() {
        vec![1_000]
    } else {
        vec![1_000, 10_000, 100_000]
    }
}

fn network(n: usize) -> Network {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/paper_uniform.toml");
    let base = load_scene(Some(std::path::Path::new(path)), &[], None).expect("scene");
    let loaded = LoadedScene::from_scene(base.scene.scaled_to_neurons(n));
    let c = culture::build(&loaded).expect("culture").culture;
    Network::from_culture(&c, &loaded.scene).expect("network")
}

fn kernels(c: &mut Criterion) {
    for n in sizes() {
        let net = network(n);
        let nn = net.neurons();
        let raster_cap = 1 << 20;
        let sim = net.sim_params(raster_cap);
        let soa = NeuronSoa::from_network(&net);
        let mut state = net.initial_state();
        let mut ring = vec![0i32; net.ring_len()];
        let mut last_spike = vec![0u32; nn];
        let mut counters = vec![0u32; COUNTER_STEPS + 1];
        let mut spikes = vec![0u32; nn];
        let mut raster = vec![0u32; 2 * raster_cap as usize];
        let mut work = IntegrateWork::new(nn);
        let stim = vec![30.0f32; net.pads()];
        let mut out = vec![0i32; net.pads()];
        let mut step = 0u32;

        let mut g = c.benchmark_group("inject");
        g.bench_with_input(BenchmarkId::from_parameter(nn), &nn, |b, _| {
            b.iter(|| {
                cpu::inject(
                    &sim,
                    &params(&net, step).stimulated(true),
                    &stim,
                    &net.stim_entries,
                    &mut ring,
                );
            })
        });
        g.finish();

        let mut g = c.benchmark_group("integrate");
        g.bench_with_input(BenchmarkId::from_parameter(nn), &nn, |b, _| {
            b.iter(|| {
                counters.iter_mut().for_each(|x| *x = 0);
                cpu::integrate(
                    &sim,
                    &params(&net, step),
                    &soa,
                    &mut state,
                    &mut ring,
                    &mut counters,
                    &mut spikes,
                    &mut raster,
                    &mut last_spike,
                    net.dynamics.table.values(),
                    &mut work,
                );
                step = step.wrapping_add(1);
            })
        });
        g.finish();

        let list: Vec<u32> = (0..nn as u32).step_by(150).collect();
        let mut dc = vec![0u32; COUNTER_STEPS + 1];
        dc[COUNTER_STEPS] = list.len() as u32;
        let mut g = c.benchmark_group("deliver");
        g.bench_with_input(BenchmarkId::from_parameter(nn), &nn, |b, _| {
            b.iter(|| {
                cpu::deliver(
                    &sim,
                    &params(&net, step),
                    &dc,
                    black_box(&list),
                    &net.row_ptr,
                    &net.row_split,
                    &net.syn,
                    &net.weights,
                    &state,
                    &mut ring,
                );
                step = step.wrapping_add(1);
            })
        });
        g.finish();

        let mut g = c.benchmark_group("readout");
        g.bench_with_input(BenchmarkId::from_parameter(nn), &nn, |b, _| {
            b.iter(|| {
                cpu::readout(
                    &sim,
                    &params(&net, step),
                    &state,
                    &net.readout_ptr,
                    &net.readout_entries,
                    &mut out,
                )
            })
        });
        g.finish();
    }
}

criterion_group!(benches, kernels);
criterion_main!(benches);

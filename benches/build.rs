//! Criterion benchmarks of building a culture: one group per stage (`plating`, `growth`) and the
//! whole `build`, at 10 k, 100 k and 1 M surviving cells (same density as the paper scene, larger
//! dish). `CULTURESIM_BENCH_QUICK=1` keeps only the 10 k size for a quick run.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use culturesim::culture::{self, growth};
use culturesim::scene::{LoadedScene, Scene, load_scene};

fn paper_scene() -> Scene {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/paper_uniform.toml");
    load_scene(Some(std::path::Path::new(path)), &[], None)
        .expect("paper scene")
        .scene
}

fn sizes() -> Vec<usize> {
    if std::env::var_os("CULTURESIM_BENCH_QUICK").is_some() {
        vec![10_000]
    } else {
        vec![10_000, 100_000, 1_000_000]
    }
}

fn bench_build(c: &mut Criterion) {
    let base = paper_scene();
    for &n in &sizes() {
        let scene = base.scaled_to_neurons(n);
        let loaded = LoadedScene::from_scene(scene.clone());
        let seed = scene.run.seed;
        let (_, plated) = culture::plate_scene(&loaded).expect("plating");
        let samples = if n >= 1_000_000 { 10 } else { 20 };
        let time = Duration::from_secs(if n >= 1_000_000 { 60 } else { 10 });

        let mut g = c.benchmark_group("plating");
        g.sample_size(samples).measurement_time(time);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| culture::plate_scene(black_box(&loaded)).unwrap())
        });
        g.finish();

        let mut g = c.benchmark_group("growth");
        g.sample_size(samples).measurement_time(time);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                growth::grow(
                    black_box(&plated.cells),
                    scene.dish.size_um as f32,
                    &scene.growth,
                    &scene.synapses,
                    seed,
                    None,
                )
                .unwrap()
            })
        });
        g.finish();

        let mut g = c.benchmark_group("build");
        g.sample_size(samples).measurement_time(time);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| culture::build(black_box(&loaded)).unwrap())
        });
        g.finish();
    }
}

criterion_group!(benches, bench_build);
criterion_main!(benches);

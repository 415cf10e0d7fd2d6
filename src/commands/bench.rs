//! `culturesim bench`: cultures of several sizes (the scene's density on a larger dish), each run
//! unstimulated on each engine; reports steps/s, the real-time factor, synaptic events/s and the
//! time per kernel of the simulation loop alone (building the culture is timed apart).

use std::time::Instant;

use serde::Serialize;

use crate::engine::{BatchOutput, Engine, EngineKind, EngineOptions, Network};
use crate::scene::LoadedScene;
use crate::session::{self, RunStats, SessionError};

/// One (engine, size) measurement. JSON key names are a contract (see the README).
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub engine: String,
    pub adapter: String,
    pub neurons: usize,
    pub synapses: usize,
    pub build_seconds: f64,
    /// Biological seconds of the untimed warm-up before the measurement.
    pub warmup_bio_seconds: f64,
    pub bio_seconds: f64,
    pub wall_seconds: f64,
    pub steps_per_s: f64,
    pub realtime_factor: f64,
    pub synaptic_events_per_s: f64,
    pub mean_rate_hz: f64,
    /// Seconds per simulated second in each kernel: CPU clock around each kernel function; GPU
    /// timestamps between dispatches, where the adapter has them (absent otherwise).
    pub kernel_seconds_per_bio_s: Option<KernelTimes>,
    /// `integrate`'s memory traffic per second of its own time, GB/s (its counted bytes per
    /// neuron-step, [`BenchRow::integrate_bytes_per_neuron_step`], × neurons × steps ÷ its
    /// seconds; against the machine's bandwidth, the kernel's share of its roofline).
    pub integrate_gbytes_per_s: Option<f64>,
    /// The bytes `integrate` moves per neuron-step, counted from the code
    /// ([`cpu::INTEGRATE_BYTES_PER_NEURON_STEP`](crate::engine::cpu::INTEGRATE_BYTES_PER_NEURON_STEP),
    /// [`gpu::INTEGRATE_BYTES_PER_NEURON_STEP`](crate::engine::gpu::INTEGRATE_BYTES_PER_NEURON_STEP)).
    pub integrate_bytes_per_neuron_step: u64,
    /// CPU rows: this machine's memory bandwidth in the same run, a STREAM-like triad on every
    /// thread of the engine's pool ([`triad_gbytes_per_s`]); absent for the GPU.
    pub triad_gbytes_per_s: Option<f64>,
}

/// The bytes `integrate` moves per neuron-step on an engine.
fn integrate_bytes(kind: EngineKind) -> u64 {
    match kind {
        EngineKind::Cpu => crate::engine::cpu::INTEGRATE_BYTES_PER_NEURON_STEP,
        EngineKind::Gpu => crate::engine::gpu::INTEGRATE_BYTES_PER_NEURON_STEP,
    }
}

/// `integrate`'s GB/s, from its seconds per simulated second.
fn integrate_gbytes_per_s(
    kind: EngineKind,
    neurons: usize,
    s: Option<&KernelTimes>,
) -> Option<f64> {
    let s = s.filter(|s| s.integrate > 0.0)?;
    let bytes = integrate_bytes(kind) as f64;
    Some(bytes * neurons as f64 * 1000.0 / s.integrate / 1e9)
}

/// Elements of each array of the triad: 3 × 160 MB, far beyond any cache.
const TRIAD_LEN: usize = 20 << 20;

/// The machine's memory bandwidth as STREAM's triad measures it (McCalpin 1995): a = b + s·c
/// over f64 arrays of 20 Mi elements (3 × 160 MB), split over every thread of rayon's pool (the CPU engine's
/// threads), best of five passes after one untimed pass (which also maps the pages); 24 bytes
/// per element, as STREAM counts (the write-allocate read of `a` is not counted).
pub fn triad_gbytes_per_s() -> f64 {
    use rayon::prelude::*;
    let mut a = vec![0f64; TRIAD_LEN];
    let b = vec![1f64; TRIAD_LEN];
    let c = vec![2f64; TRIAD_LEN];
    let chunk = TRIAD_LEN.div_ceil(rayon::current_num_threads().max(1));
    let mut best = f64::INFINITY;
    for pass in 0..6 {
        let s = 3.0 + pass as f64;
        let t = Instant::now();
        a.par_chunks_mut(chunk)
            .zip(b.par_chunks(chunk).zip(c.par_chunks(chunk)))
            .for_each(|(a, (b, c))| {
                for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                    *a = b + s * c;
                }
            });
        let dt = t.elapsed().as_secs_f64();
        std::hint::black_box(&a);
        if pass > 0 {
            best = best.min(dt);
        }
    }
    (24 * TRIAD_LEN) as f64 / best / 1e9
}

pub use crate::engine::KernelTimes;

/// Measure `engines` at every size in `neurons`.
pub fn bench(
    base: &LoadedScene,
    neurons: &[usize],
    engines: &[EngineKind],
    timing: Timing,
    notice: &mut dyn FnMut(&str),
) -> Result<Vec<BenchRow>, SessionError> {
    let mut rows = Vec::new();
    for &n in neurons {
        let mut loaded = base.clone();
        loaded.scene = base.scene.scaled_to_neurons(n);
        let (culture, build_seconds) = session::open_culture(&loaded, None, None)?;
        let net = session::open_network(&loaded, &culture)?;
        let opts = EngineOptions {
            timing: true,
            ..EngineOptions::from_scene(&loaded.scene)
        };
        for &kind in engines {
            // The engine asked for, never the auto fallback: a GPU that fails is skipped.
            let mut quiet = |_: &str| {};
            let mut engine =
                match session::open_engine(net.clone(), &opts.clone().on(kind), &mut quiet) {
                    Ok(e) => e,
                    Err(e) => {
                        notice(&format!("bench: skipping {kind} at {n} neurons: {e}"));
                        continue;
                    }
                };
            let row = measure(
                engine.as_mut(),
                &net,
                timing,
                opts.batch_steps,
                build_seconds,
            )?;
            notice(&format!(
                "bench: {} {:>9} neurons: {:>8.1}x real time, {:.3e} synaptic events/s",
                row.engine, row.neurons, row.realtime_factor, row.synaptic_events_per_s
            ));
            rows.push(row);
        }
    }
    Ok(rows)
}

/// Wall time of the untimed warm-up before each measurement. Short measurements of a freshly
/// built culture on the CPU run up to twice as slowly for their first 0.1–0.3 s (measured at
/// 8 000 neurons: 18–31× real time over 3 s against 43–45× over 30 s; cause not found), so the
/// warm-up runs whole batches until this much wall time has passed.
pub const WARMUP_S: f64 = 0.5;

/// The untimed warm-up before each measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Warmup {
    /// Whole batches until [`WARMUP_S`] of wall time has passed (at least one): a faster
    /// build's measurement then starts later in the culture's life.
    Wall,
    /// Whole batches covering this many biological seconds (at least one batch), so that
    /// every build measures the same stretch of the culture (`bench --warmup`).
    Bio(f64),
}

/// How long each measurement runs, and its warm-up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Biological seconds timed.
    pub duration_s: f64,
    pub warmup: Warmup,
}

/// The untimed warm-up: `step(steps)` in whole batches of `batch` steps (the last one shorter
/// where `Bio` asks for less), at least once; returns the steps run.
fn warm_up<E>(
    warmup: Warmup,
    batch: usize,
    mut step: impl FnMut(usize) -> Result<(), E>,
) -> Result<u64, E> {
    let warm = Instant::now();
    // Warmup::Bio's length in steps (at least one).
    let bio = match warmup {
        Warmup::Wall => None,
        Warmup::Bio(s) => Some(((s * 1000.0).round() as u64).max(1)),
    };
    let mut done = 0u64;
    loop {
        let steps = bio.map_or(batch, |total| (total - done).min(batch as u64) as usize);
        step(steps)?;
        done += steps as u64;
        let over = match bio {
            None => warm.elapsed().as_secs_f64() >= WARMUP_S,
            Some(total) => done >= total,
        };
        if over {
            return Ok(done);
        }
    }
}

/// Run `engine` unstimulated for the timed duration after the untimed warm-up.
fn measure(
    engine: &mut dyn Engine,
    net: &Network,
    timing: Timing,
    batch: usize,
    build_seconds: f64,
) -> Result<BenchRow, SessionError> {
    let pads = net.pads();
    let total = (timing.duration_s * 1000.0).round().max(1.0) as u64;
    let stim = vec![0f32; batch * pads];
    let mut out = BatchOutput::default();
    // Warm-up (pipelines, caches, the start-up transient), not timed.
    let warm_batch = batch.min(total as usize);
    let warm = warm_up(timing.warmup, warm_batch, |steps| {
        engine.step_batch(&stim[..steps * pads], steps, &mut out)
    })?;
    let base_kernels = engine.kernel_seconds();
    let degree = |i: u32| (net.row_ptr[i as usize + 1] - net.row_ptr[i as usize]) as u64;
    let mut stats = RunStats::default();
    let mut events = 0u64;
    let t = Instant::now();
    while stats.steps < total {
        let steps = (total - stats.steps).min(batch as u64) as usize;
        engine.step_batch(&stim[..steps * pads], steps, &mut out)?;
        stats.add_batch(&out, &net.excitatory);
        events += out.spikes.iter().map(|&(_, i)| degree(i)).sum::<u64>();
    }
    let wall = t.elapsed().as_secs_f64();
    let exc = net.excitatory.iter().filter(|&&e| e).count();
    let st = stats.report(net.neurons(), exc, wall);
    let kernel = engine
        .kernel_seconds()
        .map(|s| s.since(&base_kernels.unwrap_or_default(), st.bio_seconds));
    Ok(BenchRow {
        engine: engine.kind().to_string(),
        adapter: engine.adapter(),
        neurons: net.neurons(),
        synapses: net.synapses(),
        build_seconds,
        warmup_bio_seconds: warm as f64 / 1000.0,
        bio_seconds: st.bio_seconds,
        wall_seconds: wall,
        steps_per_s: total as f64 / wall,
        realtime_factor: st.realtime_factor,
        synaptic_events_per_s: events as f64 / wall,
        mean_rate_hz: st.mean_rate_hz,
        integrate_gbytes_per_s: integrate_gbytes_per_s(
            engine.kind(),
            net.neurons(),
            kernel.as_ref(),
        ),
        integrate_bytes_per_neuron_step: integrate_bytes(engine.kind()),
        triad_gbytes_per_s: (engine.kind() == EngineKind::Cpu).then(triad_gbytes_per_s),
        kernel_seconds_per_bio_s: kernel,
    })
}

/// One (engine, number of cultures) measurement of `bench --cultures`: K cultures of the scene's
/// own size (seeds `run.seed`, `run.seed + 1`, …) stepped together by one GPU engine (a
/// [`GpuBatch`](crate::engine::gpu::GpuBatch)), or one after another by the CPU engine (the
/// baseline). JSON key names are a contract (see the README).
#[derive(Debug, Clone, Serialize)]
pub struct CulturesRow {
    pub engine: String,
    pub adapter: String,
    pub cultures: usize,
    /// Neurons of all cultures together.
    pub neurons: usize,
    pub synapses: usize,
    pub build_seconds: f64,
    /// Simulated seconds of each culture.
    pub bio_seconds: f64,
    pub wall_seconds: f64,
    /// Neuron-steps of all cultures per wall second.
    pub neuron_steps_per_s: f64,
    /// Simulated seconds per wall second of each culture (all cultures at once: the batch's
    /// pace on the GPU; on the CPU, run one after another, each culture's share).
    pub realtime_factor_per_culture: f64,
    pub mean_rate_hz: f64,
    /// Seconds per simulated second in each kernel, for the whole batch (GPU timestamps, where
    /// the adapter has them).
    pub kernel_seconds_per_bio_s: Option<KernelTimes>,
    /// As in [`BenchRow`], for the whole batch.
    pub integrate_gbytes_per_s: Option<f64>,
}

/// Measure `engines` with every number of cultures in `counts`.
pub fn bench_cultures(
    base: &LoadedScene,
    counts: &[usize],
    engines: &[EngineKind],
    timing: Timing,
    notice: &mut dyn FnMut(&str),
) -> Result<Vec<CulturesRow>, SessionError> {
    let mut rows = Vec::new();
    let max = counts.iter().copied().max().unwrap_or(0);
    let t = Instant::now();
    let mut nets = Vec::with_capacity(max);
    for c in 0..max {
        let mut loaded = base.clone();
        loaded.scene.run.seed = base.scene.run.seed.wrapping_add(c as u64);
        let (culture, _) = session::open_culture(&loaded, None, None)?;
        nets.push(session::open_network(&loaded, &culture)?);
    }
    let build_each = t.elapsed().as_secs_f64() / max.max(1) as f64;
    let opts = EngineOptions::from_scene(&base.scene);
    for &k in counts {
        let nets = &nets[..k];
        for &kind in engines {
            let row = match kind {
                EngineKind::Gpu => measure_batch(nets, &opts, timing),
                EngineKind::Cpu => measure_one_by_one(nets, &opts, timing),
            };
            let mut row = match row {
                Ok(r) => r,
                Err(e) => {
                    notice(&format!("bench: skipping {kind} with {k} cultures: {e}"));
                    continue;
                }
            };
            row.build_seconds = build_each * k as f64;
            notice(&format!(
                "bench: {} {:>5} cultures ({:>9} neurons): {:>8.1}x real time each, {:.3e} \
                 neuron-steps/s",
                row.engine, k, row.neurons, row.realtime_factor_per_culture, row.neuron_steps_per_s
            ));
            rows.push(row);
        }
    }
    Ok(rows)
}

fn totals(nets: &[Network]) -> (usize, usize, usize) {
    let neurons = nets.iter().map(Network::neurons).sum();
    let synapses = nets.iter().map(Network::synapses).sum();
    let exc = nets
        .iter()
        .map(|n| n.excitatory.iter().filter(|&&e| e).count())
        .sum();
    (neurons, synapses, exc)
}

/// K cultures in one GPU batch, unstimulated, after an untimed warm-up as [`measure`]'s.
fn measure_batch(
    nets: &[Network],
    opts: &EngineOptions,
    timing: Timing,
) -> Result<CulturesRow, SessionError> {
    use crate::engine::gpu::GpuBatch;
    let k = nets.len();
    let batch = opts.batch_steps.max(1);
    let raster = nets.iter().map(|n| opts.raster_for(n)).max().unwrap_or(0);
    let mut engine = GpuBatch::new(nets.to_vec(), opts.gpu_float, batch, raster, true)?;
    let total = (timing.duration_s * 1000.0).round().max(1.0) as u64;
    let stims: Vec<Vec<f32>> = nets.iter().map(|n| vec![0f32; batch * n.pads()]).collect();
    let mut outs = vec![BatchOutput::default(); k];
    let step = |engine: &mut GpuBatch, steps: usize, outs: &mut [BatchOutput]| {
        let refs: Vec<&[f32]> = stims
            .iter()
            .zip(nets)
            .map(|(s, n)| &s[..steps * n.pads()])
            .collect();
        engine.step_cultures(&refs, steps, outs)
    };
    let warm_batch = batch.min(total as usize);
    warm_up(timing.warmup, warm_batch, |steps| {
        step(&mut engine, steps, &mut outs)
    })?;
    let base_kernels = engine.kernel_seconds();
    let (neurons, synapses, exc) = totals(nets);
    let mut stats = RunStats::default();
    let t = Instant::now();
    let mut done = 0u64;
    while done < total {
        let steps = (total - done).min(batch as u64) as usize;
        step(&mut engine, steps, &mut outs)?;
        for (o, n) in outs.iter().zip(nets) {
            stats.add_batch(o, &n.excitatory);
        }
        done += steps as u64;
    }
    let wall = t.elapsed().as_secs_f64();
    let bio = total as f64 / 1000.0;
    let spikes = stats.report(neurons, exc, wall).spikes_total;
    let kernel = engine
        .kernel_seconds()
        .map(|s| s.since(&base_kernels.unwrap_or_default(), bio));
    Ok(CulturesRow {
        engine: EngineKind::Gpu.to_string(),
        adapter: engine.adapter().to_string(),
        cultures: k,
        neurons,
        synapses,
        build_seconds: 0.0,
        bio_seconds: bio,
        wall_seconds: wall,
        neuron_steps_per_s: neurons as f64 * total as f64 / wall,
        realtime_factor_per_culture: bio / wall,
        mean_rate_hz: spikes as f64 / (neurons as f64 * bio),
        integrate_gbytes_per_s: integrate_gbytes_per_s(EngineKind::Gpu, neurons, kernel.as_ref()),
        kernel_seconds_per_bio_s: kernel,
    })
}

/// The CPU baseline: the same K cultures one after another on the CPU engine.
fn measure_one_by_one(
    nets: &[Network],
    opts: &EngineOptions,
    timing: Timing,
) -> Result<CulturesRow, SessionError> {
    let (neurons, synapses, _) = totals(nets);
    let (mut wall, mut spikes, mut bio, mut adapter) = (0.0, 0u64, 0.0, String::new());
    for net in nets {
        let mut quiet = |_: &str| {};
        let mut engine =
            session::open_engine(net.clone(), &opts.clone().on(EngineKind::Cpu), &mut quiet)?;
        let row = measure(engine.as_mut(), net, timing, opts.batch_steps, 0.0)?;
        wall += row.wall_seconds;
        bio = row.bio_seconds;
        spikes += (row.mean_rate_hz * row.neurons as f64 * row.bio_seconds).round() as u64;
        adapter = row.adapter;
    }
    Ok(CulturesRow {
        engine: EngineKind::Cpu.to_string(),
        adapter,
        cultures: nets.len(),
        neurons,
        synapses,
        build_seconds: 0.0,
        bio_seconds: bio,
        wall_seconds: wall,
        neuron_steps_per_s: neurons as f64 * bio * 1000.0 / wall,
        realtime_factor_per_culture: bio / wall,
        mean_rate_hz: spikes as f64 / (neurons as f64 * bio),
        kernel_seconds_per_bio_s: None,
        integrate_gbytes_per_s: None,
    })
}

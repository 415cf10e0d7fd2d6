//! `culturesim run`: build (or load) the culture, open an engine, run the scene's schedule
//! headless as fast as possible, stream the 60 pad voltages to disk, write them as an LVM file
//! (1 ms per row, volts, one column per electrode named by its label), and summarise.
//!
//! Memory stays bounded: each batch's pad voltages go to a spool file beside the LVM (raw f64
//! rows) and are dropped. When the run ends — at its duration, or early when the stop flag is
//! raised (Ctrl-C, SIGTERM) — the LVM is written from the spool with the true number of
//! samples in its header, to a temporary name renamed into place, and the spool is removed; an
//! interrupted run therefore leaves a valid, complete LVM of what was simulated.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::Serialize;

use crate::backend::{Backend, BackendSummary};
use crate::culture::{self, Culture, file};
use crate::engine::{self, BatchOutput, EngineOptions, Network, rng};
use crate::io::lvm::{LvmWriteOptions, LvmWriter};
use crate::scene::LoadedScene;
use crate::stimulus::Stimulus;

/// What to run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Use this culture file instead of building the scene's culture.
    pub culture: Option<PathBuf>,
    /// Override the duration, s.
    pub duration_s: Option<f64>,
    /// Write pad voltages here.
    pub lvm: Option<PathBuf>,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Raised to stop the run early (Ctrl-C); checked between batches.
    pub stop: Option<Arc<AtomicBool>>,
    /// Write the plots (`total_motion.png`, `raster.png`, `pad_traces.png`,
    /// `activation.png`) into this folder.
    pub plots: Option<PathBuf>,
    /// Record every message to this MCAP file.
    pub record: Option<PathBuf>,
}

/// Send the backend's last dish state and what it produced to the recorder.
fn record_step(
    rec: &mut dyn crate::io::record::Sink,
    backend: &Backend,
    row: &[f64],
) -> Result<(), crate::io::record::RecordError> {
    let t = backend.time_s();
    rec.dish_state(t, row)?;
    for &c in backend.last_spikes() {
        rec.spike(t, c)?;
    }
    if let Some(d) = backend.last_decision() {
        rec.decision(d.t_s, &d.v, d.command.as_deref(), &d.arm)?;
    }
    Ok(())
}

/// Activity during one epoch of the schedule.
#[derive(Debug, Clone, Serialize)]
pub struct EpochReport {
    pub start_s: f64,
    pub end_s: f64,
    pub pads: String,
    /// Mean rate of all neurons, Hz.
    pub rate_hz: f64,
    /// Mean rate of the neurons within half a pad radius of the left-half / right-half pads, Hz.
    pub rate_near_left_hz: f64,
    pub rate_near_right_hz: f64,
    /// Spikes the backend detected per left-half / right-half pad per second (what the decoder
    /// sees; 0 while the detector is still learning its statistics).
    pub detected_left_per_pad_hz: f64,
    pub detected_right_per_pad_hz: f64,
}

/// The summary JSON of a run (key names are a contract, see the README).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub engine: String,
    pub adapter: String,
    pub neurons: usize,
    pub synapses: usize,
    pub seed: u64,
    pub steps: u64,
    pub bio_seconds: f64,
    pub wall_seconds: f64,
    pub realtime_factor: f64,
    pub build_seconds: f64,
    pub spikes_total: u64,
    pub mean_rate_hz: f64,
    pub rate_exc_hz: f64,
    pub rate_inh_hz: f64,
    pub faults: u64,
    pub raster_dropped: u64,
    pub epochs: Vec<EpochReport>,
    pub lvm: Option<String>,
    /// The run was stopped before its duration (Ctrl-C); everything above covers what ran.
    pub interrupted: bool,
    /// The backend's record: spikes per channel, commands, total motion.
    #[serde(flatten)]
    pub backend: BackendSummary,
}

/// A dish-state value as the LVM file stores it (LabVIEW's 6-decimal text, read back), so the
/// live backend sees exactly what a replay of the file will see.
pub fn as_recorded(v: f64) -> f64 {
    crate::io::lvm::recorded_value(v)
}

/// Makes the dish states of an engine's batch: each pad's voltage sum plus the readout noise
/// and the stimulation artefact, in volts as the LVM file stores them; the reference
/// electrode reads 0.
pub struct DishStates {
    pub noise: ReadoutNoise,
    pub gain_v_per_mv: f64,
    pub artefact_gain: f64,
    pub reference: Option<usize>,
}

impl DishStates {
    pub fn new(loaded: &LoadedScene, culture: &Culture) -> DishStates {
        let scene = &loaded.scene;
        DishStates {
            noise: ReadoutNoise::new(loaded, culture.seed),
            gain_v_per_mv: scene.readout.gain_v_per_mv,
            artefact_gain: scene.stimulus.artefact_gain,
            reference: culture.layout.reference,
        }
    }

    /// Dish state of step `s` of `out`, given that step's stimulus per pad.
    pub fn fill(&self, out: &BatchOutput, s: usize, stim: &[f32], row: &mut [f64]) {
        let t = out.first_step + s as u64;
        for (p, v) in row.iter_mut().enumerate() {
            *v = if Some(p) == self.reference {
                0.0
            } else {
                let artefact = self.artefact_gain * stim[p] as f64;
                as_recorded(
                    (out.pad_mv(s, p) + self.noise.at(p, t) + artefact) * self.gain_v_per_mv,
                )
            };
        }
    }
}

/// Pad-voltage rows spooled to disk as little-endian f64, then written as an LVM file.
struct Spool {
    path: PathBuf,
    out: BufWriter<std::fs::File>,
    rows: u64,
    width: usize,
}

impl Spool {
    fn create(lvm: &Path, width: usize) -> anyhow::Result<Spool> {
        let path = crate::io::files::hidden_sibling(lvm, "rows");
        let f = std::fs::File::create(&path)
            .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", path.display()))?;
        Ok(Spool {
            path,
            out: BufWriter::with_capacity(1 << 20, f),
            rows: 0,
            width,
        })
    }

    fn push(&mut self, row: &[f64]) -> std::io::Result<()> {
        for v in row {
            self.out.write_all(&v.to_le_bytes())?;
        }
        self.rows += 1;
        Ok(())
    }

    /// Write the LVM file from the spool (atomically) and remove the spool.
    fn finish(
        mut self,
        lvm: &Path,
        channels: &[String],
        opts: &LvmWriteOptions,
    ) -> anyhow::Result<()> {
        self.out.flush()?;
        drop(self.out);
        let (rows, width, spool) = (self.rows, self.width, &self.path);
        crate::io::files::write_atomically(lvm, |out| -> anyhow::Result<()> {
            let mut w = LvmWriter::new(out, channels, 0.001, rows, opts)?;
            let mut r = BufReader::with_capacity(1 << 20, std::fs::File::open(spool)?);
            let mut bytes = vec![0u8; 8 * width];
            let mut row = vec![0f64; width];
            for _ in 0..rows {
                r.read_exact(&mut bytes)?;
                for (v, b) in row.iter_mut().zip(bytes.chunks_exact(8)) {
                    *v = f64::from_le_bytes(b.try_into().unwrap_or([0; 8]));
                }
                w.write_row(&row)?;
            }
            w.finish()?;
            Ok(())
        })
        .map_err(|e| {
            anyhow::anyhow!(
                "writing {} failed: {e} (the pad voltages are kept in {})",
                lvm.display(),
                spool.display()
            )
        })?;
        let _ = std::fs::remove_file(&self.path);
        Ok(())
    }
}

/// The culture a run uses: from `--culture`, or built from the scene.
pub fn culture_for(loaded: &LoadedScene, opts: &RunOptions) -> anyhow::Result<(Culture, f64)> {
    let t = Instant::now();
    let c = match &opts.culture {
        Some(path) => file::load(path)?,
        None => culture::build(loaded)?.culture,
    };
    Ok((c, t.elapsed().as_secs_f64()))
}

/// LVM header date and time (`YYYY/MM/DD`, `HH:MM:SS.ffffff`) of now, UTC.
pub fn lvm_now() -> (String, String) {
    let stamp = humantime::format_rfc3339_micros(std::time::SystemTime::now()).to_string();
    // 2026-12-13T09:53:29.123456Z
    let date = stamp.get(0..10).unwrap_or("1904-01-01").replace('-', "/");
    let time = stamp.get(11..26).unwrap_or("00:00:00.000000").to_string();
    (date, time)
}

/// Host-side readout noise (white + mains), identical for every engine.
pub struct ReadoutNoise {
    key: (u32, u32),
    white_mv: f32,
    mains_hz: f64,
    mains_mv: f64,
}

impl ReadoutNoise {
    pub fn new(loaded: &LoadedScene, seed: u64) -> Self {
        let r = &loaded.scene.readout;
        Self {
            key: rng::stream_key(seed, rng::STREAM_READOUT_NOISE),
            white_mv: r.noise_mv_rms as f32,
            mains_hz: r.mains_hz,
            mains_mv: r.mains_mv,
        }
    }

    /// Noise of pad `p` at global step `t`, mV.
    pub fn at(&self, p: usize, t: u64) -> f64 {
        let mut v = 0.0;
        if self.white_mv > 0.0 {
            v += (self.white_mv * rng::normal(self.key, p as u32, t as u32)) as f64;
        }
        if self.mains_mv > 0.0 {
            let phase = std::f64::consts::TAU * self.mains_hz * t as f64 / 1000.0;
            v += self.mains_mv * phase.sin();
        }
        v
    }
}

/// Run a scene.
pub fn run(
    loaded: &LoadedScene,
    opts: &RunOptions,
    notice: &mut dyn FnMut(&str),
) -> anyhow::Result<RunSummary> {
    let scene = &loaded.scene;
    let (culture, build_seconds) = culture_for(loaded, opts)?;
    let stimulus = Stimulus::from_scene(loaded, &culture.layout)?;
    let duration_s = opts
        .duration_s
        .or(scene.run.duration_s)
        .unwrap_or_else(|| scene.stimulus.schedule_s());
    if !(duration_s > 0.0 && duration_s.is_finite()) {
        anyhow::bail!("the run has no length: give --duration SECONDS or stimulus epochs");
    }
    let total_steps = (duration_s * 1000.0).round() as u64;
    let net = Network::from_culture(&culture, scene)?;
    let near = near_sets(&net, &culture);
    let (mut engine, line) = engine::open(net, &EngineOptions::from_scene(scene))?;
    notice(&line);
    let net = engine.network().clone();
    let pads = net.pads();
    let dish = DishStates::new(loaded, &culture);

    let lvm_options = {
        let (date, time) = lvm_now();
        LvmWriteOptions {
            date,
            time,
            description: Some(format!(
                "culturesim {}: {} neurons, seed {}",
                env!("CARGO_PKG_VERSION"),
                net.neurons(),
                culture.seed
            )),
            ..Default::default()
        }
    };
    let mut backend = Backend::new(scene, &culture.layout)?;
    if scene.arm.driver != crate::scene::ArmDriver::Sim {
        notice("arm: `run` drives the simulated arm; arm.driver applies to `culturesim loop`");
    }
    if opts.plots.is_some() {
        backend.collect_plot_data(&culture.layout)?;
    }
    let mut recorder = match &opts.record {
        Some(p) => Some(crate::io::record::Recorder::create(p, &net.pad_names)?),
        None => None,
    };
    let mut spool = match &opts.lvm {
        Some(path) => Some(Spool::create(path, pads)?),
        None => None,
    };

    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(total_steps);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} ms  {per_sec}  eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };

    let batch = scene.run.batch_steps as usize;
    let to_readout_only = scene.stimulus.target == crate::scene::StimTarget::Readout;
    let mut zero_amps: Vec<f32> = Vec::new();
    let mut amps = Vec::new();
    let mut out = BatchOutput::default();
    let mut row = vec![0f64; pads];
    let (mut spikes, mut spikes_exc, mut faults, mut dropped) = (0u64, 0u64, 0u64, 0u64);
    let mut epoch_counts = vec![(0u64, 0u64, 0u64); stimulus.epochs.len()];
    let mut epoch_detected = vec![(0u64, 0u64); stimulus.epochs.len()];
    let t0 = Instant::now();
    let mut done = 0u64;
    let stopped = || {
        opts.stop
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
    };
    while done < total_steps && !stopped() {
        let steps = (total_steps - done).min(batch as u64) as usize;
        stimulus.fill(done, steps, &mut amps);
        // The artefact-only control stimulates no neuron; the artefact is added below either way.
        if to_readout_only {
            zero_amps.clear();
            zero_amps.resize(amps.len(), 0.0);
            engine.step_batch(&zero_amps, steps, &mut out)?;
        } else {
            engine.step_batch(&amps, steps, &mut out)?;
        }
        spikes += out.spikes_total();
        faults += out.faults;
        dropped += out.raster_dropped;
        for &(s, i) in &out.spikes {
            let t = out.first_step + s as u64;
            if net.excitatory[i as usize] {
                spikes_exc += 1;
            }
            if let Some(k) = stimulus
                .epochs
                .iter()
                .position(|e| e.start <= t && t < e.end)
            {
                let c = &mut epoch_counts[k];
                c.0 += 1;
                c.1 += near.left[i as usize] as u64;
                c.2 += near.right[i as usize] as u64;
            }
        }
        for s in 0..steps {
            let t = out.first_step + s as u64;
            dish.fill(&out, s, &amps[s * pads..(s + 1) * pads], &mut row);
            backend.push_stimulated(&row, &amps[s * pads..(s + 1) * pads]);
            if let Some(k) = stimulus
                .epochs
                .iter()
                .position(|e| e.start <= t && t < e.end)
            {
                for &c in backend.last_spikes() {
                    epoch_detected[k].0 += near.left_pads[c] as u64;
                    epoch_detected[k].1 += near.right_pads[c] as u64;
                }
            }
            if let Some(rec) = recorder.as_mut() {
                let pads = stimulus
                    .epoch_at(t)
                    .map(|e| e.pads.as_slice())
                    .unwrap_or(&[]);
                crate::io::record::Sink::stimulation(rec, t as f64 / 1000.0, pads)?;
                record_step(rec, &backend, &row)?;
            }
            if let Some(w) = spool.as_mut() {
                w.push(&row)?;
            }
        }
        done += steps as u64;
        bar.set_position(done);
    }
    let wall = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let interrupted = done < total_steps;
    if let (Some(sp), Some(path)) = (spool, &opts.lvm) {
        sp.finish(path, &net.pad_names, &lvm_options)?;
    }
    if let Some(rec) = recorder {
        rec.finish()?;
    }
    // Everything below describes the steps that ran.
    let total_steps = done;
    let backend_summary = backend.summary();
    if let (Some(dir), Some(data)) = (&opts.plots, backend.plot_data()) {
        crate::backend::plots::write_plots(
            dir,
            data,
            &backend_summary,
            &stimulus.epochs,
            total_steps as f64 / 1000.0,
        )
        .map_err(anyhow::Error::msg)?;
    }
    let n = net.neurons() as f64;
    let n_exc = net.excitatory.iter().filter(|&&e| e).count() as f64;
    let bio = (total_steps as f64 / 1000.0).max(1e-3);
    let count = |m: &[bool]| m.iter().filter(|&&b| b).count().max(1) as f64;
    let (n_left, n_right) = (count(&near.left), count(&near.right));
    let (pads_left, pads_right) = (count(&near.left_pads), count(&near.right_pads));
    let epochs = stimulus
        .epochs
        .iter()
        .zip(epoch_counts.iter().zip(&epoch_detected))
        .filter(|(e, _)| e.start < total_steps)
        .map(|(e, (c, d))| {
            let secs = ((e.end.min(total_steps) - e.start) as f64 / 1000.0).max(1e-3);
            EpochReport {
                start_s: e.start as f64 / 1000.0,
                end_s: e.end.min(total_steps) as f64 / 1000.0,
                pads: e.label.clone(),
                rate_hz: c.0 as f64 / (n * secs),
                rate_near_left_hz: c.1 as f64 / (n_left * secs),
                rate_near_right_hz: c.2 as f64 / (n_right * secs),
                detected_left_per_pad_hz: d.0 as f64 / (pads_left * secs),
                detected_right_per_pad_hz: d.1 as f64 / (pads_right * secs),
            }
        })
        .collect();
    Ok(RunSummary {
        engine: engine.kind().to_string(),
        adapter: engine.adapter(),
        neurons: net.neurons(),
        synapses: net.synapses(),
        seed: culture.seed,
        steps: total_steps,
        bio_seconds: bio,
        wall_seconds: wall,
        realtime_factor: if wall > 0.0 {
            bio / wall
        } else {
            f64::INFINITY
        },
        build_seconds,
        spikes_total: spikes,
        mean_rate_hz: spikes as f64 / (n * bio),
        rate_exc_hz: spikes_exc as f64 / (n_exc.max(1.0) * bio),
        rate_inh_hz: (spikes - spikes_exc) as f64 / ((n - n_exc).max(1.0) * bio),
        faults,
        raster_dropped: dropped,
        epochs,
        lvm: opts.lvm.as_ref().map(|p| p.display().to_string()),
        interrupted,
        backend: backend_summary,
    })
}

/// Neurons within half a pad radius (stimulation weight ≥ 0.5) of the left-half and right-half
/// pads: the cells a pad stimulates and senses most.
/// The neurons near the left-half / right-half pads, and those pads' indices.
struct Near {
    left: Vec<bool>,
    right: Vec<bool>,
    left_pads: Vec<bool>,
    right_pads: Vec<bool>,
}

fn near_sets(net: &Network, culture: &Culture) -> Near {
    let n = net.neurons();
    let (mut left, mut right) = (vec![false; n], vec![false; n]);
    let set = |name: &str| {
        culture
            .layout
            .pads(&crate::scene::PadSet::Named(name.into()), "pads")
            .unwrap_or_default()
    };
    let (l, r) = (set("left"), set("right"));
    for e in net.stim_entries.iter().filter(|e| e.weight >= 0.5) {
        if l.contains(&(e.pad as usize)) {
            left[e.neuron as usize] = true;
        }
        if r.contains(&(e.pad as usize)) {
            right[e.neuron as usize] = true;
        }
    }
    let mask = |set: &[usize]| {
        let mut m = vec![false; net.pads()];
        for &p in set {
            m[p] = true;
        }
        m
    };
    Near {
        left,
        right,
        left_pads: mask(&l),
        right_pads: mask(&r),
    }
}

/// What `replay` reports.
#[derive(Debug, Clone, Serialize)]
pub struct ReplaySummary {
    pub source: String,
    pub dish_states: u64,
    pub seconds: f64,
    pub wall_seconds: f64,
    pub realtime: bool,
    pub interrupted: bool,
    #[serde(flatten)]
    pub backend: BackendSummary,
}

/// Play an LVM recording through the backend as if it came from a culture: channels matched to
/// the scene's electrodes by name, one row per dish state, paced to the wall clock with
/// `realtime`.
pub fn replay(
    loaded: &LoadedScene,
    path: &Path,
    realtime: bool,
    stop: Option<Arc<AtomicBool>>,
    plots: Option<&Path>,
    record: Option<&Path>,
) -> anyhow::Result<ReplaySummary> {
    let scene = &loaded.scene;
    let layout = crate::culture::layout_for(loaded)?;
    let mut reader = crate::io::lvm::LvmReader::open(path)?;
    if (reader.delta_x() - 0.001).abs() > 1e-9 {
        anyhow::bail!(
            "{}: Delta_X is {} s; dish states come at 1 kHz (0.001 s)",
            path.display(),
            reader.delta_x()
        );
    }
    let channels = reader.channels().to_vec();
    let mut index = Vec::with_capacity(layout.electrodes.len());
    for e in &layout.electrodes {
        match channels.iter().position(|c| *c == e.name) {
            Some(i) => index.push(i),
            None => anyhow::bail!(
                "{}: the recording has no channel `{}` for electrode {} of the layout (its \
                 channels: {})",
                path.display(),
                e.name,
                e.name,
                channels.join(", ")
            ),
        }
    }
    if let Some(extra) = channels
        .iter()
        .find(|c| !layout.electrodes.iter().any(|e| &e.name == *c))
    {
        anyhow::bail!(
            "{}: the recording's channel `{extra}` is not an electrode of the layout",
            path.display()
        );
    }
    let mut backend = Backend::new(scene, &layout)?;
    if plots.is_some() {
        backend.collect_plot_data(&layout)?;
    }
    // The scene's schedule says what was stimulated when (the recording does not), for artefact
    // blanking and subtraction, as in the live run.
    let stimulus = crate::stimulus::Stimulus::from_scene(loaded, &layout)?;
    let mut amps: Vec<f32> = Vec::new();
    let names: Vec<String> = layout.electrodes.iter().map(|e| e.name.clone()).collect();
    let mut recorder = match record {
        Some(p) => Some(crate::io::record::Recorder::create(p, &names)?),
        None => None,
    };
    let mut row = Vec::new();
    let mut state = vec![0f64; index.len()];
    let t0 = Instant::now();
    let mut k = 0u64;
    let stopped = || stop.as_ref().is_some_and(|f| f.load(Ordering::Relaxed));
    while reader.next_row(&mut row)? {
        if stopped() {
            break;
        }
        if realtime {
            let due = std::time::Duration::from_millis(k);
            let now = t0.elapsed();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        for (s, &i) in state.iter_mut().zip(&index) {
            *s = row[i];
        }
        stimulus.fill(k, 1, &mut amps);
        backend.push_stimulated(&state, &amps);
        if let Some(rec) = recorder.as_mut() {
            record_step(rec, &backend, &state)?;
        }
        k += 1;
    }
    if let Some(rec) = recorder {
        rec.finish()?;
    }
    let backend_summary = backend.summary();
    if let (Some(dir), Some(data)) = (plots, backend.plot_data()) {
        let epochs = crate::stimulus::schedule(scene, &layout)?;
        crate::backend::plots::write_plots(dir, data, &backend_summary, &epochs, k as f64 / 1000.0)
            .map_err(anyhow::Error::msg)?;
    }
    Ok(ReplaySummary {
        source: path.display().to_string(),
        dish_states: k,
        seconds: k as f64 / 1000.0,
        wall_seconds: t0.elapsed().as_secs_f64(),
        realtime,
        interrupted: stopped(),
        backend: backend_summary,
    })
}

//! `neuron`, `bench` and `devices`: one isolated neuron, engine speed, the GPU adapters.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};

use super::args::{BenchArgs, DevicesArgs, NeuronArgs};
use super::{load, no_scene_args, note, stdout};
use crate::engine::{self, EngineKind, single};

/// `culturesim neuron`: one noise-free neuron under constant current.
pub fn neuron(a: NeuronArgs) -> Result<ExitCode> {
    no_scene_args("neuron", &a.scene_args)?;
    let t: single::SingleType = a.neuron_type.parse().map_err(anyhow::Error::msg)?;
    if !a.current.is_finite() {
        bail!("--current must be a finite number");
    }
    if a.duration_ms == 0 || a.duration_ms > 100_000_000 {
        bail!("--duration-ms must be within [1, 100000000]");
    }
    if let Some(p) = &a.plot {
        crate::io::plot::Format::of(p).map_err(anyhow::Error::msg)?;
    }
    let _outputs = crate::files::claim::Claims::new()
        .file("--plot", a.plot.as_deref())
        .acquire()?;
    let r = single::run_single(t, a.current, a.duration_ms, a.engine)?;
    if a.json {
        let v = serde_json::json!({ "spike_times_ms": r.spike_times_ms });
        stdout(&format!("{v}\n"))?;
    } else {
        let times: Vec<String> = r.spike_times_ms.iter().map(|t| t.to_string()).collect();
        stdout(&format!(
            "{} spikes in {} ms ({}): {}\n",
            r.spike_times_ms.len(),
            a.duration_ms,
            r.adapter,
            times.join(" ")
        ))?;
    }
    if let Some(path) = &a.plot {
        let mut p = crate::io::plot::LinePlot::new(
            &format!("{} neuron, I = {}", a.neuron_type, a.current),
            "time (ms)",
            "v (mV)",
        );
        p.add(
            "v",
            r.trace_mv
                .iter()
                .enumerate()
                .map(|(k, &v)| ((k + 1) as f64, v))
                .collect(),
        );
        p.marks = r.spike_times_ms.iter().map(|&t| t as f64).collect();
        p.save(path).map_err(anyhow::Error::msg)?;
    }
    if r.faults > 0 {
        super::note(&format!(
            "{} diverged steps (first ending at {} ms): the integration left the range where it \
             is stable (v below {:.1} mV, or a non-finite state), so the spikes above are not the \
             model's",
            r.faults,
            r.first_fault_ms.unwrap_or(0),
            single::IZH_STABLE_MIN_MV
        ));
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// Fewest neurons `bench` scales a culture to: below about ten the scaled dish has only a few
/// sites, and their adhesion cannot hold the scene's density.
const MIN_BENCH_NEURONS: usize = 100;

/// `culturesim bench`: engines over culture sizes.
pub fn bench(a: BenchArgs) -> Result<ExitCode> {
    if !(a.duration > 0.0 && a.duration <= 1e5) {
        bail!(
            "--duration {}: must be within (0, 100000] seconds",
            a.duration
        );
    }
    let warmup = match a.warmup {
        None => crate::commands::bench::Warmup::Wall,
        Some(w) if (0.0..=1e5).contains(&w) => crate::commands::bench::Warmup::Bio(w),
        Some(w) => bail!("--warmup {w}: must be within [0, 100000] seconds"),
    };
    if let Some(&n) = a
        .neurons
        .iter()
        .find(|&&n| !(MIN_BENCH_NEURONS..=engine::MAX_NEURONS).contains(&n))
    {
        bail!(
            "--neurons {n}: each count must be within [{MIN_BENCH_NEURONS}, {}] (a smaller \
             culture's dish has too few sites for the scene's density)",
            engine::MAX_NEURONS
        );
    }
    if a.neurons.is_empty() {
        bail!("--neurons: give at least one count");
    }
    let kinds: Vec<EngineKind> = if a.engine.is_empty() {
        let mut k = vec![EngineKind::Cpu];
        if engine::gpu::hardware_adapter().is_some() {
            k.push(EngineKind::Gpu);
        }
        k
    } else {
        a.engine.clone()
    };
    let path = a
        .scene
        .clone()
        .unwrap_or_else(|| PathBuf::from(crate::scene::BENCH_SCENE_PATH));
    let loaded = load(Some(&path), &a.scene_args)?;
    let timing = crate::commands::bench::Timing {
        duration_s: a.duration,
        warmup,
    };
    if !a.cultures.is_empty() {
        return bench_cultures(&loaded, &a, &kinds, timing);
    }
    let rows =
        crate::commands::bench::bench(&loaded, &a.neurons, &kinds, timing, &mut |l| note(l))?;
    if a.json {
        stdout(&format!("{}\n", serde_json::to_string_pretty(&rows)?))?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut t = String::from(
        "engine   neurons    synapses  build s   steps/s   x real time  syn events/s  rate Hz\n",
    );
    for r in &rows {
        t.push_str(&format!(
            "{:<6} {:>9} {:>11} {:>8.2} {:>9.0} {:>12.2} {:>13.3e} {:>8.2}\n",
            r.engine,
            r.neurons,
            r.synapses,
            r.build_seconds,
            r.steps_per_s,
            r.realtime_factor,
            r.synaptic_events_per_s,
            r.mean_rate_hz
        ));
        if let Some(s) = &r.kernel_seconds_per_bio_s {
            t.push_str(&kernel_line(s));
        }
        if let Some(g) = r.integrate_gbytes_per_s {
            let triad = r.triad_gbytes_per_s.map_or(String::new(), |m| {
                format!(" against a triad of {m:.1} GB/s")
            });
            t.push_str(&format!(
                "       integrate moves {} bytes per neuron-step: {g:.1} GB/s{triad}\n",
                r.integrate_bytes_per_neuron_step
            ));
        }
    }
    stdout(&t)?;
    Ok(ExitCode::SUCCESS)
}

/// The table's line of seconds per simulated second in each kernel.
fn kernel_line(s: &crate::engine::KernelTimes) -> String {
    let learn = if s.learn > 0.0 {
        format!(", learn {:.4} s", s.learn)
    } else {
        String::new()
    };
    format!(
        "       per simulated s: inject {:.4} s, integrate {:.4} s, deliver {:.4} s, readout \
         {:.4} s{learn}\n",
        s.inject, s.integrate, s.deliver, s.readout
    )
}

/// `culturesim bench --cultures K,…` (each count at most what one GPU engine takes in a sweep,
/// [`MAX_GPU_BATCH`](crate::sweep::MAX_GPU_BATCH)).
fn bench_cultures(
    loaded: &crate::scene::LoadedScene,
    a: &BenchArgs,
    kinds: &[EngineKind],
    timing: crate::commands::bench::Timing,
) -> Result<ExitCode> {
    let max = crate::sweep::MAX_GPU_BATCH;
    if let Some(&k) = a.cultures.iter().find(|&&k| !(1..=max).contains(&k)) {
        bail!("--cultures {k}: each count must be within [1, {max}]");
    }
    let rows =
        crate::commands::bench::bench_cultures(loaded, &a.cultures, kinds, timing, &mut |l| {
            note(l)
        })?;
    if a.json {
        stdout(&format!("{}\n", serde_json::to_string_pretty(&rows)?))?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut t =
        String::from("engine  cultures    neurons  x real time each  neuron-steps/s  rate Hz\n");
    for r in &rows {
        t.push_str(&format!(
            "{:<6} {:>9} {:>10} {:>17.2} {:>15.3e} {:>8.2}\n",
            r.engine,
            r.cultures,
            r.neurons,
            r.realtime_factor_per_culture,
            r.neuron_steps_per_s,
            r.mean_rate_hz
        ));
        if let Some(s) = &r.kernel_seconds_per_bio_s {
            t.push_str(&kernel_line(s));
        }
    }
    stdout(&t)?;
    Ok(ExitCode::SUCCESS)
}

/// `culturesim devices`: the adapters wgpu sees.
pub fn devices(a: DevicesArgs) -> Result<ExitCode> {
    no_scene_args("devices", &a.scene_args)?;
    let list = engine::gpu::list_adapters();
    if a.json {
        stdout(&format!("{}\n", serde_json::to_string_pretty(&list)?))?;
        return Ok(ExitCode::SUCCESS);
    }
    if list.is_empty() {
        stdout(
            "no GPU adapters (on Linux without a GPU, install mesa-vulkan-drivers for llvmpipe)\n",
        )?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut text = String::new();
    for (i, a) in list.iter().enumerate() {
        text.push_str(&format!(
            "{i}: {} [{} {}] driver {} {}\n   shader_int64 {}, passthrough_shaders {} (strict \
             float: {}), max storage binding {} MiB, max buffer {} MiB\n",
            a.name,
            a.backend,
            a.device_type,
            a.driver,
            a.driver_info,
            a.shader_int64,
            a.passthrough_shaders,
            if a.passthrough_shaders && a.backend == "Vulkan" {
                "yes"
            } else {
                "no"
            },
            a.max_storage_buffer_binding_size >> 20,
            a.max_buffer_size >> 20
        ));
    }
    stdout(&text)?;
    Ok(ExitCode::SUCCESS)
}

//! One isolated, noise-free neuron under constant current (`culturesim neuron`): the model
//! checks against Izhikevich's published firing patterns and the LIF's analytic rate run here,
//! on either engine.
//!
//! Faults: besides the engines' own (a state that left the finite range), an Izhikevich step that
//! ends below [`IZH_STABLE_MIN_MV`] is counted as one. There the explicit 0.5 ms half-step is
//! unstable (|1 + h·∂v'/∂v| > 1), so v oscillates with growing amplitude until it "spikes": a
//! strong hyperpolarising current (`--current=-1000`) would otherwise report a spike train that
//! is an artefact of the integration, not the model.

use super::model::{self, LifParams};
use super::{BatchOutput, Engine, EngineError, EngineOptions, Network, open};
use crate::scene::{EngineChoice, NeuronClass, NeuronModel};

/// Which single neuron.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SingleType {
    Izhikevich(NeuronClass),
    Lif,
}

/// A neuron type `culturesim neuron --type` does not know.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown neuron type `{0}`: use rs, fs, ib, ch, lts, tc, rz or lif")]
pub struct UnknownNeuronType(pub String);

impl std::str::FromStr for SingleType {
    type Err = UnknownNeuronType;
    fn from_str(s: &str) -> Result<Self, UnknownNeuronType> {
        Ok(match s {
            "rs" => SingleType::Izhikevich(NeuronClass::Rs),
            "fs" => SingleType::Izhikevich(NeuronClass::Fs),
            "ib" => SingleType::Izhikevich(NeuronClass::Ib),
            "ch" => SingleType::Izhikevich(NeuronClass::Ch),
            "lts" => SingleType::Izhikevich(NeuronClass::Lts),
            "tc" => SingleType::Izhikevich(NeuronClass::Tc),
            "rz" => SingleType::Izhikevich(NeuronClass::Rz),
            "lif" => SingleType::Lif,
            other => return Err(UnknownNeuronType(other.to_string())),
        })
    }
}

/// What a single-neuron run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct SingleRun {
    /// Spike times, ms: a spike produced by step n (0-based) is at n + 1 ms.
    pub spike_times_ms: Vec<u64>,
    /// Membrane voltage after each step (the spike peak on spike steps), mV.
    pub trace_mv: Vec<f64>,
    pub adapter: String,
    /// Steps whose state left the finite range (the engine's faults) or the half-step's
    /// stable range ([`IZH_STABLE_MIN_MV`]): the run's output is not the model's.
    pub faults: u64,
    /// Time of the first diverged step, ms (the step's end), if any.
    pub first_fault_ms: Option<u64>,
}

/// The lowest membrane potential at which the Izhikevich half-step v ← v + h·v'(v) (h = 0.5 ms)
/// is stable: |1 + h·(2·K2·v + K1)| ≤ 1 needs v ≥ (−2/h − K1) / (2·K2) = −112.5 mV.
pub const IZH_STABLE_MIN_MV: f64 =
    (-2.0 / 0.5 - super::structs::IZH_K1 as f64) / (2.0 * super::structs::IZH_K2 as f64);

/// The network of one neuron of this type.
pub fn single_network(t: SingleType) -> Network {
    match t {
        SingleType::Izhikevich(class) => Network::single(
            NeuronModel::Izhikevich,
            model::preset(class),
            LifParams::default(),
        ),
        SingleType::Lif => Network::single(
            NeuronModel::Lif,
            model::preset(NeuronClass::Rs),
            LifParams::default(),
        ),
    }
}

/// Run one neuron of type `t` under constant `current` for `duration_ms` steps.
pub fn run_single(
    t: SingleType,
    current: f32,
    duration_ms: u64,
    engine: EngineChoice,
) -> Result<SingleRun, EngineError> {
    let net = single_network(t);
    let batch = 1000usize;
    let opts = EngineOptions {
        choice: engine,
        gpu_float: crate::scene::GpuFloat::Strict,
        batch_steps: batch,
        raster_capacity: batch as u32,
        timing: false,
    };
    let (mut e, _) = open(net, &opts)?;
    let mut r = run_on(e.as_mut(), current, duration_ms, batch)?;
    if let SingleType::Izhikevich(class) = t {
        let (n, first) = unstable_steps(model::preset(class), current, duration_ms);
        r.faults += n;
        r.first_fault_ms = r.first_fault_ms.into_iter().chain(first).min();
    }
    Ok(r)
}

/// Steps of a noise-free Izhikevich neuron under `current` whose half-steps start or end below
/// [`IZH_STABLE_MIN_MV`], and the end (ms) of the first. The intermediate half-step is not in
/// the engines' output (a diverging step reports the spike peak), so the neuron's recurrence is
/// replayed here on the host — the same scheme as the engines, checked, not trusted bit for bit.
pub fn unstable_steps(p: model::IzhParams, current: f32, duration_ms: u64) -> (u64, Option<u64>) {
    use super::structs::{IZH_K0, IZH_K1, IZH_K2, V_PEAK};
    let dv = |v: f32, u: f32| ((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u + current;
    let (mut v, mut u) = (p.c, p.b * p.c);
    let (mut n, mut first) = (0u64, None);
    for k in 0..duration_ms {
        let v1 = v + 0.5 * dv(v, u);
        let v2 = v1 + 0.5 * dv(v1, u);
        u += p.a * (p.b * v2 - u);
        let low = IZH_STABLE_MIN_MV as f32;
        if v < low || v1 < low || v2 < low || !v2.is_finite() {
            n += 1;
            first.get_or_insert(k + 1);
        }
        if !(v2.is_finite() && u.is_finite()) {
            (v, u) = (p.c, p.b * p.c);
        } else if v2 >= V_PEAK {
            (v, u) = (p.c, u + p.d);
        } else {
            v = v2;
        }
    }
    (n, first)
}

/// Run a single-neuron network already open on an engine.
pub fn run_on(
    e: &mut dyn Engine,
    current: f32,
    duration_ms: u64,
    batch: usize,
) -> Result<SingleRun, EngineError> {
    let mut spikes = Vec::new();
    let mut trace = Vec::with_capacity(duration_ms as usize);
    let mut left = duration_ms;
    let stim = vec![current; batch];
    let mut out = BatchOutput::default();
    let mut faults = 0u64;
    let mut first_fault_ms = None;
    while left > 0 {
        let steps = (left as usize).min(batch);
        e.step_batch(&stim[..steps], steps, &mut out)?;
        if out.faults > 0 {
            faults += out.faults;
            // The batch's end: the engine counts faults per batch, not per step.
            first_fault_ms.get_or_insert(out.first_step + steps as u64);
        }
        for &(s, _) in &out.spikes {
            spikes.push(out.first_step + s as u64 + 1);
        }
        for s in 0..steps {
            trace.push(out.pad_mv(s, 0));
        }
        left -= steps as u64;
    }
    Ok(SingleRun {
        spike_times_ms: spikes,
        trace_mv: trace,
        adapter: e.adapter(),
        faults,
        first_fault_ms,
    })
}

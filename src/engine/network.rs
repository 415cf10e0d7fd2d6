//! The network an engine runs, in the form both engines upload: per-neuron parameters, the CSR
//! synapses packed for the GPU (target | delay << 24, fixed-point weights), and the pads' lists of
//! nearby neurons with distance weights for stimulation and readout.
//!
//! Distance weighting (stimulation and readout alike, the paper's assumption that a pad senses and
//! stimulates the same neighbourhood): w(d) = 1 − d / radius for d ≤ radius, 0 beyond.

use super::decay::DecayTable;
use super::model::{self, IzhParams, LifParams};
use super::rng;
use super::{
    CURRENT_SCALE, KIND_EXC, KIND_INH, MAX_DELAY_MS, MAX_NEURONS, MODEL_IZHIKEVICH, MODEL_LIF,
    NeuronParams, ReadoutEntry, STATE_SECTIONS, SimParams, StepGains, StepParams, StimEntry,
};
use crate::culture::spatial::SpatialHash;
use crate::culture::{CellKind, Culture};
use crate::scene::{NeuronClass, NeuronModel, Pacemaker, Pharmacology, Plasticity, Scene};

/// Why a culture cannot be turned into a network.
#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    #[error("the culture has {0} neurons; the engines address at most 16777216")]
    TooManyNeurons(usize),
    #[error("a synapse has a delay of {0} ms; the engines support at most 255 ms")]
    DelayTooLong(u16),
    #[error(
        "the culture has no neurons: no plated cell survived (plating.density_per_mm2, \
         plating.survival and the adhesion map decide how many do)"
    )]
    Empty,
}

/// An uploaded-ready network.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    pub seed: u64,
    pub model: NeuronModel,
    pub lif: LifParams,
    pub neurons: Vec<NeuronParams>,
    /// Initial v (mV) and u of every neuron.
    pub v0: Vec<f32>,
    pub u0: Vec<f32>,
    pub row_ptr: Vec<u32>,
    /// Where each neuron's row turns from excitatory to inhibitory targets (rows list their
    /// excitatory targets first).
    pub row_split: Vec<u32>,
    /// target | delay << 24.
    pub syn: Vec<u32>,
    /// Weights in 2⁻¹⁶ units of input current.
    pub weights: Vec<i32>,
    pub ring_slots: u32,
    pub pad_names: Vec<String>,
    pub stim_entries: Vec<StimEntry>,
    /// `readout_ptr[p]..readout_ptr[p + 1]` index `readout_entries` for pad p.
    pub readout_ptr: Vec<u32>,
    pub readout_entries: Vec<ReadoutEntry>,
    /// Neurons that are excitatory (for rates by type).
    pub excitatory: Vec<bool>,
    /// The slow dynamics, as the engines use them.
    pub dynamics: Dynamics,
    /// Long-term plasticity (`[plasticity.stdp]`), where it is on.
    pub learning: Option<super::Learning>,
}

/// The slow processes of a network: short-term plasticity, the NMDA-like and adaptation
/// currents (their decays in the shared table) and the drugs.
#[derive(Debug, Clone, PartialEq)]
pub struct Dynamics {
    pub table: DecayTable,
    /// Tsodyks–Markram per class (E→E, E→I, I→E, I→I): U and the table slots of τ_rec, τ_facil.
    pub stp_u: [f32; 4],
    pub stp_rec: [u32; 4],
    pub stp_fac: [u32; 4],
    /// Per-step decays of the NMDA-like and adaptation currents (the table's Δ = 1 values).
    pub nmda_decay: f32,
    pub adapt_decay: f32,
    /// Share of the excitatory charge on the NMDA-like current.
    pub nmda_fraction: f64,
    pub pharmacology: Pharmacology,
    /// The gains of every step when no drug is applied during the run (computed once).
    constant: Option<StepGains>,
}

impl Dynamics {
    /// Static synapses, no slow currents, no drugs.
    pub fn none() -> Dynamics {
        Dynamics::new(
            &Plasticity {
                enabled: false,
                ..Plasticity::default()
            },
            0.0,
            100.0,
            1000.0,
            Pharmacology::default(),
        )
    }

    pub fn new(
        plasticity: &Plasticity,
        nmda_fraction: f64,
        nmda_tau_ms: f64,
        adaptation_tau_ms: f64,
        pharmacology: Pharmacology,
    ) -> Dynamics {
        let mut table = DecayTable::default();
        let (mut stp_u, mut stp_rec, mut stp_fac) = ([1.0f32; 4], [0u32; 4], [0u32; 4]);
        if plasticity.enabled {
            for (k, (_, tm)) in plasticity.classes().into_iter().enumerate() {
                stp_u[k] = tm.u as f32;
                stp_rec[k] = table.slot(tm.tau_rec_ms);
                stp_fac[k] = table.slot(tm.tau_fac_ms);
            }
        }
        let nmda = table.slot(nmda_tau_ms);
        let adapt = table.slot(adaptation_tau_ms);
        let nmda_decay = super::decay::decay(table.values(), nmda, 1);
        let adapt_decay = super::decay::decay(table.values(), adapt, 1);
        let mut d = Dynamics {
            table,
            stp_u,
            stp_rec,
            stp_fac,
            nmda_decay,
            adapt_decay,
            nmda_fraction,
            pharmacology,
            constant: None,
        };
        d.constant = d.pharmacology.is_constant().then(|| d.gains_at(0));
        d
    }

    /// The gains of step `step` (1 ms each), from the drugs then.
    pub fn gains(&self, step: u64) -> StepGains {
        self.constant.unwrap_or_else(|| self.gains_at(step))
    }

    fn gains_at(&self, step: u64) -> StepGains {
        let g = self.pharmacology.conductances_at(step as f64 * 1e-3);
        let f = self.nmda_fraction;
        StepGains {
            ampa: ((1.0 - f) * g.ampa) as f32,
            nmda: (f * (1.0 - self.nmda_decay as f64) * g.nmda) as f32,
            gaba: g.gaba_a as f32,
            na: g.sodium as f32,
        }
    }
}

/// Distance weight of a pad on a neuron.
pub fn pad_weight(d_um: f32, radius_um: f32) -> f32 {
    if d_um <= radius_um && radius_um > 0.0 {
        1.0 - d_um / radius_um
    } else {
        0.0
    }
}

impl Network {
    /// The network of a culture under a scene's neuron settings.
    pub fn from_culture(culture: &Culture, scene: &Scene) -> Result<Network, NetworkError> {
        let n = culture.cells.len();
        if n == 0 {
            return Err(NetworkError::Empty);
        }
        if n > MAX_NEURONS {
            return Err(NetworkError::TooManyNeurons(n));
        }
        let nn = &scene.neurons;
        let het_key = rng::stream_key(culture.seed, rng::STREAM_HETEROGENEITY);
        let pace_key = rng::stream_key(culture.seed, rng::STREAM_PACEMAKERS);
        let adapt_key = rng::stream_key(culture.seed, rng::STREAM_ADAPTATION);
        let mut neurons = Vec::with_capacity(n);
        let mut excitatory = Vec::with_capacity(n);
        for i in 0..n {
            let exc = culture.cells.kind[i] == CellKind::Excitatory;
            excitatory.push(exc);
            let pacemaker =
                exc && (rng::uniform(pace_key, i as u32, 0) as f64) < nn.pacemaker_fraction;
            let p: IzhParams = if pacemaker && nn.pacemaker == Pacemaker::Bursting {
                model::preset(NeuronClass::Ib)
            } else if nn.heterogeneity {
                let r = rng::uniform(het_key, i as u32, 0);
                if exc {
                    model::heterogeneous_exc(r)
                } else {
                    model::heterogeneous_inh(r)
                }
            } else if exc {
                model::preset(nn.excitatory_class)
            } else {
                model::preset(nn.inhibitory_class)
            };
            let noise = if exc { nn.noise_exc } else { nn.noise_inh } as f32;
            let adapt_step = if exc {
                let r = 2.0 * rng::uniform(adapt_key, i as u32, 0) as f64 - 1.0;
                (nn.adaptation_step * (1.0 + nn.adaptation_jitter * r)) as f32
            } else {
                0.0
            };
            neurons.push(NeuronParams {
                a: p.a,
                b: p.b,
                c: p.c,
                d: p.d,
                noise_scale: noise,
                adapt_step,
                bias: if pacemaker {
                    nn.pacemaker_bias as f32
                } else {
                    0.0
                },
                kind: if exc { KIND_EXC } else { KIND_INH },
            });
        }
        // Each row: excitatory targets first (in the culture's order), then inhibitory ones.
        let s = &culture.synapses;
        let mut syn = Vec::with_capacity(s.synapses());
        let mut weights = Vec::with_capacity(s.synapses());
        let mut row_split = Vec::with_capacity(n);
        for i in 0..n {
            let row = s.row_ptr[i] as usize..s.row_ptr[i + 1] as usize;
            for exc_targets in [true, false] {
                if !exc_targets {
                    row_split.push(syn.len() as u32);
                }
                for k in row.clone() {
                    if excitatory[s.target[k] as usize] != exc_targets {
                        continue;
                    }
                    let d = s.delay_ms[k];
                    if d as u32 > MAX_DELAY_MS {
                        return Err(NetworkError::DelayTooLong(d));
                    }
                    syn.push(s.target[k] | ((d as u32) << 24));
                    weights.push((s.weight[k] as f64 * CURRENT_SCALE as f64).round() as i32);
                }
            }
        }
        let max_delay = s.max_delay_ms().max(1) as u32;
        let ring_slots = (max_delay + 1).next_power_of_two();

        let array = &culture.array;
        let radius = array.radius_um;
        let mut stim_entries = Vec::new();
        let mut readout_ptr = vec![0u32];
        let mut readout_entries = Vec::new();
        let hash = SpatialHash::new(&culture.cells.pos_um, culture.dish_um, radius.max(1.0));
        for (p, e) in array.electrodes.iter().enumerate() {
            if Some(p) != array.reference {
                let mut near: Vec<(u32, f32)> = Vec::new();
                hash.for_each_within(e.pos_um, radius, |i, d2| {
                    let w = pad_weight(d2.sqrt(), radius);
                    if w > 0.0 {
                        near.push((i, w));
                    }
                });
                near.sort_unstable_by_key(|&(i, _)| i);
                for (i, w) in near {
                    stim_entries.push(StimEntry {
                        neuron: i,
                        pad: p as u32,
                        weight: w,
                        _pad: 0,
                    });
                    readout_entries.push(ReadoutEntry {
                        neuron: i,
                        weight: w,
                    });
                }
            }
            readout_ptr.push(readout_entries.len() as u32);
        }
        let v0 = neurons.iter().map(|_| -65.0f32).collect::<Vec<_>>();
        let u0 = neurons.iter().map(|p| p.b * -65.0).collect();
        let learning = super::Learning::new(&scene.plasticity.stdp, &s.row_ptr, &syn, &excitatory);
        Ok(Network {
            seed: culture.seed,
            model: nn.model,
            lif: LifParams::default(),
            neurons,
            v0,
            u0,
            row_ptr: s.row_ptr.clone(),
            row_split,
            syn,
            weights,
            ring_slots,
            pad_names: array.electrodes.iter().map(|e| e.name.clone()).collect(),
            stim_entries,
            readout_ptr,
            readout_entries,
            excitatory,
            dynamics: Dynamics::new(
                &scene.plasticity,
                scene.synapses.nmda_fraction,
                scene.synapses.nmda_tau_ms,
                nn.adaptation_tau_ms,
                scene.pharmacology.clone(),
            ),
            learning,
        })
    }

    /// One isolated, noise-free neuron driven through a single pad (`culturesim neuron`):
    /// v = −65 mV, u = b·v; the pad's amplitude is the input current.
    pub fn single(model_kind: NeuronModel, params: IzhParams, lif: LifParams) -> Network {
        let v0 = if model_kind == NeuronModel::Lif {
            lif.v_rest
        } else {
            -65.0
        };
        Network {
            seed: 0,
            model: model_kind,
            lif,
            neurons: vec![NeuronParams {
                a: params.a,
                b: params.b,
                c: params.c,
                d: params.d,
                noise_scale: 0.0,
                adapt_step: 0.0,
                bias: 0.0,
                kind: KIND_EXC,
            }],
            v0: vec![v0],
            u0: vec![if model_kind == NeuronModel::Lif {
                0.0
            } else {
                params.b * v0
            }],
            row_ptr: vec![0, 0],
            row_split: vec![0],
            syn: Vec::new(),
            weights: Vec::new(),
            ring_slots: 2,
            pad_names: vec!["in".into()],
            stim_entries: vec![StimEntry {
                neuron: 0,
                pad: 0,
                weight: 1.0,
                _pad: 0,
            }],
            readout_ptr: vec![0, 1],
            readout_entries: vec![ReadoutEntry {
                neuron: 0,
                weight: 1.0,
            }],
            excitatory: vec![true],
            dynamics: Dynamics::none(),
            learning: None,
        }
    }

    /// `culture` (the one this network was built from) with `weights` (this network's
    /// synapses in its order, fixed point: learned ones) as its synapse weights, in its own
    /// order; an unchanged weight keeps its value. A changed weight below 256 input-current
    /// units goes back exactly: f32 holds its 2⁻¹⁶ steps.
    pub fn culture_with_weights(&self, culture: &Culture, weights: &[i32]) -> Culture {
        let mut c = culture.clone();
        let s = &mut c.synapses;
        let mut m = 0;
        // The order `from_culture` lists them in: each row's excitatory targets, then the rest.
        for i in 0..s.row_ptr.len().saturating_sub(1) {
            let row = s.row_ptr[i] as usize..s.row_ptr[i + 1] as usize;
            for exc_targets in [true, false] {
                for k in row.clone() {
                    if self.excitatory[s.target[k] as usize] == exc_targets {
                        // An unchanged weight keeps the culture's own value.
                        if weights[m] != self.weights[m] {
                            s.weight[k] = weights[m] as f32 / CURRENT_SCALE;
                        }
                        m += 1;
                    }
                }
            }
        }
        c
    }

    pub fn neurons(&self) -> usize {
        self.neurons.len()
    }

    pub fn pads(&self) -> usize {
        self.pad_names.len()
    }

    pub fn synapses(&self) -> usize {
        self.syn.len()
    }

    /// The run-wide uniform block.
    pub fn sim_params(&self, raster_capacity: u32) -> SimParams {
        let key = rng::stream_key(self.seed, rng::STREAM_NOISE);
        let lif = &self.lif;
        let dy = &self.dynamics;
        let k = lif.decay();
        SimParams {
            n_neurons: self.neurons() as u32,
            n_pads: self.pads() as u32,
            ring_slots: self.ring_slots,
            model: match self.model {
                NeuronModel::Izhikevich => MODEL_IZHIKEVICH,
                NeuronModel::Lif => MODEL_LIF,
            },
            key0: key.0,
            key1: key.1,
            n_stim_entries: self.stim_entries.len() as u32,
            raster_capacity,
            lif_v_rest: lif.v_rest,
            lif_v_reset: lif.v_reset,
            lif_v_threshold: lif.v_threshold,
            lif_decay: k,
            lif_gain: lif.resistance * (1.0 - k),
            lif_refractory: lif.refractory_ms,
            nmda_decay: dy.nmda_decay,
            adapt_decay: dy.adapt_decay,
            stp_u: dy.stp_u,
            stp_inv_u: dy.stp_u.map(|u| 1.0 / u),
            stp_rec: dy.stp_rec,
            stp_fac: dy.stp_fac,
        }
    }

    /// The per-step block of global step `step`, batch step `batch_step`, whose pads get
    /// `amps` (the same for both engines: the drugs' gains then and whether a pad is stimulated).
    pub fn step_params(&self, step: u64, batch_step: usize, amps: &[f32]) -> StepParams {
        let stimulated = amps.iter().any(|&a| a != 0.0);
        StepParams::new(step as u32, batch_step as u32, self.dynamics.gains(step))
            .stimulated(stimulated)
    }

    /// Initial state, section by section (see [`super::S_V`] …): v, u, v_out = v, no adaptation
    /// or NMDA current, full resources (x = 1) and no facilitation (u = 0) on every synapse
    /// class, efficacy 1.
    pub fn initial_state(&self) -> Vec<f32> {
        let n = self.neurons();
        let mut s = Vec::with_capacity(STATE_SECTIONS * n);
        s.extend_from_slice(&self.v0);
        s.extend_from_slice(&self.u0);
        s.extend_from_slice(&self.v0);
        for value in [0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0] {
            s.extend(std::iter::repeat_n(value, n));
        }
        s
    }

    /// Ring entries: excitatory and inhibitory planes (`ring_slots × n` each) and the direct
    /// input (`n`).
    pub fn ring_len(&self) -> usize {
        (2 * self.ring_slots as usize + 1) * self.neurons()
    }
}

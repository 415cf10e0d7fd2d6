//! The network an engine runs, in the form both engines upload: per-neuron parameters, the CSR
//! synapses packed for the GPU (target | delay << 24, fixed-point weights), and the pads' lists of
//! nearby neurons with distance weights for stimulation and readout.
//!
//! Distance weighting (stimulation and readout alike, the paper's assumption that a pad senses and
//! stimulates the same neighbourhood): w(d) = 1 − d / radius for d ≤ radius, 0 beyond.

use super::model::{self, IzhParams, LifParams};
use super::rng;
use super::{
    CURRENT_SCALE, MAX_DELAY_MS, MAX_NEURONS, MODEL_IZHIKEVICH, MODEL_LIF, NeuronParams,
    ReadoutEntry, SimParams, StimEntry,
};
use crate::culture::spatial::SpatialHash;
use crate::culture::{CellKind, Culture};
use crate::scene::{NeuronModel, Scene};

/// Why a culture cannot be turned into a network.
#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    #[error("the culture has {0} neurons; the engines address at most 16777216")]
    TooManyNeurons(usize),
    #[error("a synapse has a delay of {0} ms; the engines support at most 255 ms")]
    DelayTooLong(u16),
    #[error("the culture has no neurons")]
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
        let mut neurons = Vec::with_capacity(n);
        let mut excitatory = Vec::with_capacity(n);
        for i in 0..n {
            let exc = culture.cells.kind[i] == CellKind::Excitatory;
            excitatory.push(exc);
            let p: IzhParams = if nn.heterogeneity {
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
            neurons.push(NeuronParams {
                a: p.a,
                b: p.b,
                c: p.c,
                d: p.d,
                noise_scale: noise,
                _pad: [0; 3],
            });
        }
        let s = &culture.synapses;
        let mut syn = Vec::with_capacity(s.synapses());
        for k in 0..s.synapses() {
            let d = s.delay_ms[k];
            if d as u32 > MAX_DELAY_MS {
                return Err(NetworkError::DelayTooLong(d));
            }
            syn.push(s.target[k] | ((d as u32) << 24));
        }
        let weights = s
            .weight
            .iter()
            .map(|&w| (w as f64 * CURRENT_SCALE as f64).round() as i32)
            .collect();
        let max_delay = s.max_delay_ms().max(1) as u32;
        let ring_slots = (max_delay + 1).next_power_of_two();

        let layout = &culture.layout;
        let radius = layout.radius_um;
        let mut stim_entries = Vec::new();
        let mut readout_ptr = vec![0u32];
        let mut readout_entries = Vec::new();
        let hash = SpatialHash::new(&culture.cells.pos_um, culture.dish_um, radius.max(1.0));
        for (p, e) in layout.electrodes.iter().enumerate() {
            if Some(p) != layout.reference {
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
        Ok(Network {
            seed: culture.seed,
            model: nn.model,
            lif: LifParams::default(),
            neurons,
            v0,
            u0,
            row_ptr: s.row_ptr.clone(),
            syn,
            weights,
            ring_slots,
            pad_names: layout.electrodes.iter().map(|e| e.name.clone()).collect(),
            stim_entries,
            readout_ptr,
            readout_entries,
            excitatory,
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
                _pad: [0; 3],
            }],
            v0: vec![v0],
            u0: vec![if model_kind == NeuronModel::Lif {
                0.0
            } else {
                params.b * v0
            }],
            row_ptr: vec![0, 0],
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
        }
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
            _pad0: 0,
            _pad1: 0,
        }
    }

    /// Initial state: v, u, v_out.
    pub fn initial_state(&self) -> Vec<f32> {
        let mut s = Vec::with_capacity(3 * self.neurons());
        s.extend_from_slice(&self.v0);
        s.extend_from_slice(&self.u0);
        s.extend_from_slice(&self.v0);
        s
    }
}

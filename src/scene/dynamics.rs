//! The culture's slow dynamics: short-term synaptic plasticity per connection class
//! (`[plasticity]`), and the culture's age (`[culture] stage`), which picks a documented
//! parameter set (see [`super::stage`]).

use serde::{Deserialize, Serialize};

/// Tsodyks–Markram parameters of one connection class. On each presynaptic spike, Δ ms after
/// the previous one: u ← u·e^(−Δ/τ_facil) + U·(1 − u·e^(−Δ/τ_facil)), x ← 1 − (1 − x)·e^(−Δ/τ_rec),
/// release r = u·x, x ← x − r; each target receives weight · r / U (so a synapse's weight is its
/// first-spike efficacy). τ_facil = 0: no facilitation (u = U at every spike).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tm {
    /// Utilisation increment U, in (0, 1].
    pub u: f64,
    /// Recovery time constant of the resources, ms (0: full recovery between spikes).
    pub tau_rec_ms: f64,
    /// Facilitation time constant, ms (0: none).
    pub tau_fac_ms: f64,
}

impl Tm {
    const fn new(u: f64, tau_rec_ms: f64, tau_fac_ms: f64) -> Tm {
        Tm {
            u,
            tau_rec_ms,
            tau_fac_ms,
        }
    }
}

/// Short-term plasticity per class. Defaults: the class values of Markram et al. 1998 and
/// Gupta et al. 2000 as used by Maass, Natschläger & Markram 2002 (E→E U 0.5, τ_rec 1.1 s,
/// τ_facil 0.05 s; E→I 0.05, 0.125 s, 1.2 s; I→E 0.25, 0.7 s, 0.02 s; I→I 0.32, 0.144 s,
/// 0.06 s; as implemented in the Graphitti culture simulator's dynamic synapses,
/// Kawasaki & Stiber 2014, Biol Cybern 108:423), except where the stage sets E→E's recovery.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Plasticity {
    /// Off: every spike releases with efficacy 1 (static synapses).
    pub enabled: bool,
    pub ee: Tm,
    pub ei: Tm,
    pub ie: Tm,
    pub ii: Tm,
    /// Long-term, spike-timing-dependent plasticity of the excitatory synapses
    /// (`[plasticity.stdp]`), apart from `enabled` above: off by default.
    pub stdp: Stdp,
}

/// How a pre/post spike pair changes a weight: `additive` (Song, Miller & Abbott 2000: a change
/// independent of the weight, clipped to [0, w_max]) or `multiplicative` (soft bounds as in van
/// Rossum, Bi & Turrigiano 2000: potentiation scaled by (w_max − w)/w_max, depression by w/w_max).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum StdpRule {
    #[default]
    Additive,
    Multiplicative,
}

/// Which spike pairs count: `nearest` (each postsynaptic spike pairs with the latest arrival at
/// the synapse, each arrival with the latest postsynaptic spike: the traces are reset to 1 at a
/// spike) or `all_to_all` (every earlier partner spike, exponentially weighted: the traces add 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum StdpPairing {
    #[default]
    Nearest,
    AllToAll,
}

/// Pair-based STDP on every synapse of an excitatory cell, timed at the synapse: a presynaptic
/// spike counts when it arrives (its step plus the axonal delay). A postsynaptic spike Δ ms
/// after an arrival adds a_plus·w_max·e^(−Δ/τ+); an arrival Δ ms after a postsynaptic spike
/// takes a_minus·w_max·e^(−Δ/τ−). Defaults: Song, Miller & Abbott (2000): τ+ = τ− = 20 ms,
/// A+ = 0.005 of the bound, A− = 1.05·A+ (depression slightly dominant, which keeps the additive
/// rule from running every weight to the bound); Bi & Poo (1998) measured windows of about
/// 20 ms on either side in hippocampal cultures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Stdp {
    /// Off: the weights stay as grown (every number as without STDP).
    pub enabled: bool,
    /// Potentiation per pair at Δ = 0, as a fraction of `w_max`.
    pub a_plus: f64,
    /// Depression per pair at Δ → 0, as a fraction of `w_max`.
    pub a_minus: f64,
    /// Potentiation window, ms.
    pub tau_plus_ms: f64,
    /// Depression window, ms.
    pub tau_minus_ms: f64,
    /// Upper bound of a plastic weight, in the units of `synapses.weight_exc` (the lower is 0).
    pub w_max: f64,
    pub rule: StdpRule,
    pub pairing: StdpPairing,
    /// Homeostatic synaptic scaling of the plastic synapses (Turrigiano et al. 1998: a neuron
    /// whose firing stays off its target rate scales all its excitatory inputs by one factor):
    /// every `scaling_period_s`, each cell's rate, averaged over `scaling_tau_s`, sets the factor
    /// 1 + `scaling_gain`·(target − rate)/target of every plastic synapse onto it. Needs
    /// `enabled`. Far faster than in a dish (hours to days), so that a run of minutes shows it.
    pub scaling: bool,
    /// The target rate, Hz.
    pub scaling_target_hz: f64,
    /// The rate's averaging time, s.
    pub scaling_tau_s: f64,
    /// How often the weights are scaled, s.
    pub scaling_period_s: f64,
    /// The factor's gain per period: the fraction of the relative rate error corrected.
    pub scaling_gain: f64,
}

impl Default for Stdp {
    fn default() -> Self {
        Self {
            enabled: false,
            a_plus: 0.005,
            a_minus: 0.00525,
            tau_plus_ms: 20.0,
            tau_minus_ms: 20.0,
            w_max: 42.0,
            rule: StdpRule::Additive,
            pairing: StdpPairing::Nearest,
            scaling: false,
            scaling_target_hz: 2.0,
            scaling_tau_s: 60.0,
            scaling_period_s: 1.0,
            scaling_gain: 0.01,
        }
    }
}

impl Default for Plasticity {
    fn default() -> Self {
        Self {
            enabled: true,
            ee: Tm::new(0.5, 1100.0, 50.0),
            ei: Tm::new(0.05, 125.0, 1200.0),
            ie: Tm::new(0.25, 700.0, 20.0),
            ii: Tm::new(0.32, 144.0, 60.0),
            stdp: Stdp::default(),
        }
    }
}

impl Plasticity {
    /// The classes in the engines' order: E→E, E→I, I→E, I→I.
    pub fn classes(&self) -> [(&'static str, Tm); 4] {
        [
            ("ee", self.ee),
            ("ei", self.ei),
            ("ie", self.ie),
            ("ii", self.ii),
        ]
    }
}

/// The culture's age.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CultureStage {
    /// First weeks in vitro: dense, strongly excitable, little adaptation: near-constant,
    /// epileptiform activity that hides the response to a stimulus.
    Young,
    /// Three to five weeks: sparse network bursts separated by quiet periods.
    #[default]
    Mature,
    /// Months in vitro: fewer, stronger connections and strong adaptation: regular, stereotyped
    /// dish-wide bursts.
    Senescent,
}

/// How the cells lie on the dish and how far their connections reach.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CultureLayout {
    /// The paper's simulated culture: plasma-fractal adhesion over the whole dish, 1000 cells per
    /// mm² plated, connections peaking at 200 µm. Every network burst takes the whole dish.
    #[default]
    Uniform,
    /// Small aggregates under the array: the cells on 200 µm discs on a 550 µm grid, connections
    /// peaking at 120 µm, a larger NMDA-like share. Bursts of varying extent; every shipped
    /// scene's culture (README, "Culture layouts").
    Aggregated,
}

/// The `[culture]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct CultureTable {
    /// Its parameter set is the default of every key it sets; keys the scene writes override it.
    pub stage: CultureStage,
    /// The layout's plating, growth and synapse values are the default of every key they set
    /// (with the stage's, see `Scene::for_culture`); keys the scene writes override them.
    pub layout: CultureLayout,
}

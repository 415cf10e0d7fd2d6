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
}

impl Default for Plasticity {
    fn default() -> Self {
        Self {
            enabled: true,
            ee: Tm::new(0.5, 1100.0, 50.0),
            ei: Tm::new(0.05, 125.0, 1200.0),
            ie: Tm::new(0.25, 700.0, 20.0),
            ii: Tm::new(0.32, 144.0, 60.0),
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

//! Scene sections of the culture: the dish and its sites, plating, growth, synapses, neurons
//! and the electrode array (µm, ms, cells/mm²).

use serde::{Deserialize, Serialize};

#[allow(unused_imports, reason = "the sections name each other's types")]
use super::*;

/// The dish surface, divided into square sites the size of a cell body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Dish {
    /// Side of the square dish surface, µm. Paper: 2500.
    pub size_um: f64,
    /// Side of one grid site, about one cell body, µm. Paper: 30.
    pub site_um: f64,
}

impl Default for Dish {
    fn default() -> Self {
        Self {
            size_um: 2500.0,
            site_um: 30.0,
        }
    }
}

impl Dish {
    /// Sites along one side of the dish.
    pub fn sites_per_side(&self) -> usize {
        if self.site_um > 0.0 && self.size_um >= self.site_um {
            (self.size_um / self.site_um).floor() as usize
        } else {
            0
        }
    }

    /// Dish area in mm².
    pub fn area_mm2(&self) -> f64 {
        (self.size_um / 1000.0).powi(2)
    }

    /// The highest plating density (cells/mm²) the grid can hold: one cell per site.
    pub fn max_density_per_mm2(&self) -> f64 {
        let n = self.sites_per_side() as f64;
        n * n / self.area_mm2()
    }
}

/// Where the adhesion probability map comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdhesionSource {
    /// Midpoint-displacement (diamond-square) plasma fractal (Fournier, Fussell and Carpenter 1982).
    Plasma,
    /// The red channel of `plating.image`, resampled to the grid (0 = never, 255 = always).
    Image,
    /// Discs of adhesive surface (`[plating.clusters]`) on an otherwise non-adhesive dish:
    /// cells in aggregates joined only by the connections that reach across the gaps, as mature
    /// cortical cultures self-organise (Okujeni et al. 2017; Segev et al. 2003) and modular
    /// cultures are patterned (Yamamoto et al. 2018).
    Clusters,
}

/// Where the cells of `adhesion = "clusters"` gather: discs of `radius_um` on a square grid of
/// `spacing_um`, centred on the dish, each centre moved by a uniform offset of up to `jitter_um`
/// along each axis (seeded by the run seed), so the gaps between neighbours vary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Clusters {
    /// Disc radius, µm.
    pub radius_um: f64,
    /// Grid spacing of the disc centres, µm.
    pub spacing_um: f64,
    /// Largest offset of a centre from its grid point along each axis, µm.
    pub jitter_um: f64,
}

impl Default for Clusters {
    fn default() -> Self {
        Self {
            radius_um: 300.0,
            spacing_um: 950.0,
            jitter_um: 80.0,
        }
    }
}

/// Plating: which sites hold a cell, which cells survive, which are excitatory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Plating {
    /// Source of the adhesion probability map.
    pub adhesion: AdhesionSource,
    /// Plasma roughness in (0, 1]: the random displacement shrinks by this factor per octave
    /// (0.5 is the classic plasma; larger is patchier).
    pub roughness: f64,
    /// Image file for `adhesion = "image"`, relative to the scene file.
    pub image: Option<String>,
    /// The discs of `adhesion = "clusters"` (defaults when absent).
    pub clusters: Option<Clusters>,
    /// Plating density, cells per mm² of dish (paper: typically 300–2000). The expected number of
    /// plated cells is density × dish area; each site holds at most one cell.
    pub density_per_mm2: f64,
    /// Probability that a plated cell survives to wiring (paper: 45–60 % die).
    pub survival: f64,
}

impl Default for Plating {
    fn default() -> Self {
        Self {
            adhesion: AdhesionSource::Plasma,
            roughness: 0.5,
            image: None,
            clusters: None,
            density_per_mm2: 1000.0,
            survival: 0.475,
        }
    }
}

/// Growth model of the connectivity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GrowthModel {
    /// Connection probability a Gaussian of the soma–soma distance (the paper's simulator).
    Gaussian,
    /// Axon tip random walk in 8 directions (Kahng, Nam and Lee 2007).
    RandomWalk,
}

/// When a random-walk axon stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WalkStop {
    /// One walk per neuron, up to `walk_max_steps`, connecting to every cell it touches until
    /// the out-degree is reached.
    OutDegree,
    /// Each walk ends at its first contact; a new walk starts from the soma, up to
    /// `walk_max_walks` walks or until the out-degree is reached.
    FirstContact,
}

/// Growth: who connects to whom.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Growth {
    pub model: GrowthModel,
    /// Mean of the Poisson out-degree (Patel, Scott and Meaney 2012: 22). A neuron stops making
    /// outgoing connections once it reaches its drawn out-degree.
    pub mean_out_degree: f64,
    /// Gaussian model: distance of the peak connection probability, µm (paper: about 200).
    pub peak_distance_um: f64,
    /// Gaussian model: standard deviation of the Gaussian, µm.
    pub sigma_um: f64,
    /// Gaussian model: connection probability at the peak distance, in [0, 1] (the paper notes
    /// that only 20–50 % of possible connections are made).
    pub peak_probability: f64,
    /// Gaussian model: pairs farther than `peak_distance_um + cutoff_sd · sigma_um` are never
    /// considered (4 SD: the probability there is below 0.04 % of the peak).
    pub cutoff_sd: f64,
    /// Random walk: step length along an axis, µm (diagonal steps are √2 longer).
    pub walk_step_um: f64,
    /// Random walk: most steps of one walk.
    pub walk_max_steps: u32,
    /// Random walk: stopping rule.
    pub walk_stop: WalkStop,
    /// Random walk with `walk_stop = "first_contact"`: most walks per neuron.
    pub walk_max_walks: u32,
    /// Random walk: a connection forms when the tip comes within this distance of a cell, µm
    /// (Kahng, Nam and Lee: 20).
    pub contact_radius_um: f64,
}

impl Default for Growth {
    fn default() -> Self {
        Self {
            model: GrowthModel::Gaussian,
            mean_out_degree: 22.0,
            peak_distance_um: 200.0,
            sigma_um: 100.0,
            peak_probability: 0.5,
            cutoff_sd: 4.0,
            walk_step_um: 10.0,
            walk_max_steps: 2000,
            walk_stop: WalkStop::OutDegree,
            walk_max_walks: 64,
            contact_radius_um: 20.0,
        }
    }
}

impl Growth {
    /// Gaussian model: the farthest soma–soma distance considered, µm.
    pub fn cutoff_um(&self) -> f64 {
        self.peak_distance_um + self.cutoff_sd * self.sigma_um
    }
}

/// Synapse weights and axonal delays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Synapses {
    /// Weight magnitude of an excitatory synapse, in the model's input-current units (Izhikevich
    /// 2003: added to I of the target at delivery). A prototype found about 6 (with 12 for
    /// inhibition) gives an asynchronous culture near 4.5 Hz.
    pub weight_exc: f64,
    /// Weight magnitude of an inhibitory synapse; the stored weight is negative.
    pub weight_inh: f64,
    /// Relative spread of weights in [0, 1]: each weight is magnitude · (1 + jitter · U(−1, 1)).
    pub weight_jitter: f64,
    /// Axonal conduction velocity, µm per ms (= mm/s; unmyelinated cultured axons: 100–500).
    /// The delay is the connection length over this, rounded to whole ms, at least 1 ms.
    pub conduction_velocity_um_per_ms: f64,
    /// Share of an excitatory synapse's charge carried by its slow, NMDA-like component, in
    /// [0, 1); the rest is the fast (AMPA-like) pulse of one step. The slow component is a
    /// current that decays with `nmda_tau_ms`.
    pub nmda_fraction: f64,
    /// Decay time constant of the NMDA-like current, ms (NMDA receptors: ~100 ms).
    pub nmda_tau_ms: f64,
}

impl Default for Synapses {
    fn default() -> Self {
        Self {
            weight_exc: 21.0,
            weight_inh: 12.0,
            weight_jitter: 0.0,
            conduction_velocity_um_per_ms: 200.0,
            nmda_fraction: 0.3,
            nmda_tau_ms: 100.0,
        }
    }
}

/// Neuron model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NeuronModel {
    /// Izhikevich (2003) simple model.
    Izhikevich,
    /// Leaky integrate-and-fire.
    Lif,
}

/// Izhikevich (2003/2004) firing classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NeuronClass {
    /// Regular spiking.
    Rs,
    /// Fast spiking.
    Fs,
    /// Intrinsically bursting.
    Ib,
    /// Chattering.
    Ch,
    /// Low-threshold spiking.
    Lts,
    /// Thalamo-cortical.
    Tc,
    /// Resonator.
    Rz,
}

/// Neuron population.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Neurons {
    /// Fraction of surviving cells that are excitatory, in [0, 1] (cortex: 80 %).
    pub excitatory_fraction: f64,
    pub model: NeuronModel,
    /// Firing class of excitatory cells (paper: RS).
    pub excitatory_class: NeuronClass,
    /// Firing class of inhibitory cells (paper: FS).
    pub inhibitory_class: NeuronClass,
    /// Izhikevich 2003 heterogeneity: parameters spread per cell with r ~ U(0, 1).
    pub heterogeneity: bool,
    /// SD of the background noise current of excitatory cells per ms. Izhikevich 2003 used 5,
    /// which in this network gives a young, busy culture (about 6.5 Hz, every pad detecting
    /// 10–20 spikes/s); 3.2 gives the sparse activity of a mature culture (about 1 Hz).
    pub noise_exc: f64,
    /// SD of the background noise current of inhibitory cells per ms (Izhikevich 2003: 2; the
    /// default keeps his 5 : 2 ratio).
    pub noise_inh: f64,
    /// Adaptation current added at each spike of an excitatory cell (input-current units); it
    /// decays with `adaptation_tau_ms` and is subtracted from the cell's input (a slow
    /// afterhyperpolarisation). 0: none.
    pub adaptation_step: f64,
    /// Decay time constant of the adaptation current, ms (seconds, as the calcium-dependent
    /// AHP).
    pub adaptation_tau_ms: f64,
    /// Relative spread of the adaptation step per cell in [0, 1]: step · (1 + jitter · U(−1, 1)).
    pub adaptation_jitter: f64,
    /// Fraction of excitatory cells that are pacemakers, in [0, 1].
    pub pacemaker_fraction: f64,
    /// What a pacemaker is: intrinsically bursting (IB) or tonically driven.
    pub pacemaker: Pacemaker,
    /// Constant input current of a pacemaker (both kinds), per ms.
    pub pacemaker_bias: f64,
}

/// Pacemaker cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pacemaker {
    /// Izhikevich's intrinsically bursting cell (c = −55 mV, d = 4).
    Bursting,
    /// A regular-spiking cell with a constant suprathreshold drive.
    Tonic,
}

impl Default for Neurons {
    fn default() -> Self {
        Self {
            excitatory_fraction: 0.8,
            model: NeuronModel::Izhikevich,
            excitatory_class: NeuronClass::Rs,
            inhibitory_class: NeuronClass::Fs,
            heterogeneity: true,
            noise_exc: 1.9,
            noise_inh: 0.76,
            adaptation_step: 0.3,
            adaptation_tau_ms: 2000.0,
            adaptation_jitter: 0.5,
            pacemaker_fraction: 0.0,
            pacemaker: Pacemaker::Bursting,
            pacemaker_bias: 0.0,
        }
    }
}

/// Electrode layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArrayKind {
    /// MCS 60MEA200/30: 8×8 grid without corners, named column-then-row `12`…`87`.
    #[serde(rename = "mcs_60mea200_30")]
    Mcs60mea200,
    /// Electrodes listed in `electrodes.file` (TOML `[[electrode]]` tables with `name`, `x_um`,
    /// `y_um` relative to the dish centre, x right and y down).
    File,
}

/// Names of the MCS 60MEA200/30 pads in name order.
pub fn mcs60_names() -> Vec<String> {
    let mut names = Vec::with_capacity(60);
    for col in 1..=8 {
        for row in 1..=8 {
            let corner = (col == 1 || col == 8) && (row == 1 || row == 8);
            if !corner {
                names.push(format!("{col}{row}"));
            }
        }
    }
    names
}

/// The multi-electrode array.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Electrodes {
    /// Which array (`electrodes.array`; written `electrodes.layout` before 2026-12-22, still
    /// read).
    #[serde(alias = "layout")]
    pub array: ArrayKind,
    /// Array file for `array = "file"`, relative to the scene file.
    pub file: Option<String>,
    /// Centre-to-centre pitch of the MCS grid, µm (60MEA200/30: 200).
    pub pitch_um: f64,
    /// Electrode diameter, µm (60MEA200/30: 30).
    pub diameter_um: f64,
    /// Sensing radius around a pad centre, µm; stimulation reaches the same radius (the paper's
    /// assumption). A prototype found about 50 µm worked best.
    pub radius_um: f64,
    /// Reference electrode, written as a flat channel (iR arrays: `15`); empty for none.
    pub reference: String,
}

impl Default for Electrodes {
    fn default() -> Self {
        Self {
            array: ArrayKind::Mcs60mea200,
            file: None,
            pitch_um: 200.0,
            diameter_um: 30.0,
            radius_um: 50.0,
            reference: "15".to_string(),
        }
    }
}

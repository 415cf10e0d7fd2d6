//! Scenes: one TOML file describes one experiment (dish, plating, growth, neurons, electrodes,
//! stimulus schedule, backend, control, arm, camera, run).
//!
//! The structs here are plain serde data with `deny_unknown_fields`; every field has a default,
//! and [`Scene::default`] is the paper's culture and run (Shultz et al. 2014). Units are in the key
//! names (`_um`, `_ms`, `_s`, `_hz`, `_per_mm2`) or documented on the field. Loading, `--set`
//! overrides and the error locations live in [`load`]; semantic checks in [`validate`].

mod load;
mod validate;

pub use load::{LoadedScene, SceneError, load_scene, parse_scene_text};
pub use validate::Invalid;

use serde::{Deserialize, Serialize};

/// The scene every command uses when none is given.
pub const DEFAULT_SCENE_PATH: &str = "scenes/paper_left_right.toml";

/// One experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// Free text shown by `info`.
    pub description: String,
    pub dish: Dish,
    pub plating: Plating,
    pub growth: Growth,
    pub synapses: Synapses,
    pub neurons: Neurons,
    pub electrodes: Electrodes,
    pub stimulus: Stimulus,
    pub readout: Readout,
    pub backend: Backend,
    pub detector: Detector,
    pub activation: Activation,
    pub control: Control,
    pub arm: Arm,
    pub camera: Camera,
    pub perception: Perception,
    #[serde(rename = "loop")]
    pub closed_loop: ClosedLoop,
    pub run: Run,
}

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
}

impl Default for Synapses {
    fn default() -> Self {
        Self {
            weight_exc: 6.0,
            weight_inh: 12.0,
            weight_jitter: 0.0,
            conduction_velocity_um_per_ms: 200.0,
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
}

impl Default for Neurons {
    fn default() -> Self {
        Self {
            excitatory_fraction: 0.8,
            model: NeuronModel::Izhikevich,
            excitatory_class: NeuronClass::Rs,
            inhibitory_class: NeuronClass::Fs,
            heterogeneity: false,
            noise_exc: 3.2,
            noise_inh: 1.28,
        }
    }
}

/// Electrode layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LayoutKind {
    /// MCS 60MEA200/30: 8×8 grid without corners, named column-then-row `12`…`87`.
    #[serde(rename = "mcs_60mea200_30")]
    Mcs60mea200,
    /// Electrodes listed in `electrodes.file` (TOML `[[electrode]]` tables with `name`, `x_um`,
    /// `y_um` relative to the dish centre, x right and y down).
    File,
}

/// The multi-electrode array.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Electrodes {
    pub layout: LayoutKind,
    /// Layout file for `layout = "file"`, relative to the scene file.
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
            layout: LayoutKind::Mcs60mea200,
            file: None,
            pitch_um: 200.0,
            diameter_um: 30.0,
            radius_um: 50.0,
            reference: "15".to_string(),
        }
    }
}

/// Where the stimulus waveform comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StimulusSource {
    /// Generated rectangular pulse train.
    Pulses,
    /// A channel of an LVM recording, one sample per 1 ms step.
    Lvm,
}

/// Where the stimulus goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StimTarget {
    Neurons,
    Readout,
}

/// Which pads an epoch stimulates: `"none"`, `"left"` (columns 1–4), `"right"` (columns 5–8),
/// `"all"`, or a list of electrode names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PadSet {
    Named(String),
    List(Vec<String>),
}

/// One epoch of the stimulus schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Epoch {
    /// Length of the epoch, s.
    pub duration_s: f64,
    /// Pads stimulated during the epoch.
    pub pads: PadSet,
}

/// The stimulus and its schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Stimulus {
    pub source: StimulusSource,
    /// Pulse amplitude, mV added to the membrane voltage at the pad centre.
    pub amplitude_mv: f64,
    /// Pulse width, ms.
    pub pulse_width_ms: f64,
    /// Pulse rate, Hz.
    pub pulse_rate_hz: f64,
    /// LVM recording for `source = "lvm"`, relative to the scene file.
    pub lvm_file: Option<String>,
    /// Channel (column name) of the recording to play.
    pub lvm_channel: Option<String>,
    /// Play the recording inverted.
    pub lvm_invert: bool,
    /// Gain from recorded volts to mV on the membrane (a recording in µV needs a large gain).
    pub lvm_gain: f64,
    /// Subtract the channel's mean before playing it (an MEA amplifier is AC-coupled; a DC
    /// offset would otherwise become a constant input current).
    pub lvm_ac_couple: bool,
    /// Where the stimulus goes: `neurons` (injected into the neurons near the pads, and seen
    /// as an artefact on the stimulated pads' signals) or `readout` (the artefact-only control:
    /// added to the pad signals only, no neuron touched).
    pub target: StimTarget,
    /// Artefact on a stimulated pad's signal, mV of the voltage sum per mV of stimulus.
    pub artefact_gain: f64,
    /// Epochs in order; the run lasts their total unless `run.duration_s` says otherwise.
    pub epochs: Vec<Epoch>,
}

impl Default for Stimulus {
    /// The paper's simulated run: 5 s none, 20 s left, 10 s none, 20 s right, 5 s none.
    fn default() -> Self {
        let epoch = |duration_s: f64, pads: &str| Epoch {
            duration_s,
            pads: PadSet::Named(pads.to_string()),
        };
        Self {
            source: StimulusSource::Pulses,
            amplitude_mv: 30.0,
            pulse_width_ms: 1.0,
            pulse_rate_hz: 10.0,
            lvm_file: None,
            lvm_channel: None,
            lvm_invert: false,
            lvm_gain: 1000.0,
            lvm_ac_couple: true,
            target: StimTarget::Neurons,
            artefact_gain: 1.0,
            epochs: vec![
                epoch(5.0, "none"),
                epoch(20.0, "left"),
                epoch(10.0, "none"),
                epoch(20.0, "right"),
                epoch(5.0, "none"),
            ],
        }
    }
}

impl Stimulus {
    /// Total length of the schedule, s.
    pub fn schedule_s(&self) -> f64 {
        self.epochs.iter().map(|e| e.duration_s).sum()
    }
}

/// Pad readout: the scale of the recorded signal and an optional noise model (added by the
/// host to both engines' output alike; the reference electrode stays flat).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Readout {
    /// Volts written per mV of the distance-weighted voltage sum (1e-3: the sum in volts).
    pub gain_v_per_mv: f64,
    /// White noise added to every pad, RMS, in mV of the voltage sum.
    pub noise_mv_rms: f64,
    /// Mains hum: 0 (off), 50 or 60 Hz.
    pub mains_hz: f64,
    /// Mains hum amplitude, mV of the voltage sum.
    pub mains_mv: f64,
}

impl Default for Readout {
    fn default() -> Self {
        Self {
            gain_v_per_mv: 1e-3,
            noise_mv_rms: 0.0,
            mains_hz: 0.0,
            mains_mv: 0.0,
        }
    }
}

/// Acquisition front end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Backend {
    /// Mains notch before detection: 0 = off, 50 or 60 Hz.
    pub notch_hz: f64,
    /// Also notch the harmonics of `notch_hz` below the Nyquist frequency.
    pub notch_harmonics: bool,
}

impl Default for Backend {
    fn default() -> Self {
        Self {
            notch_hz: 0.0,
            notch_harmonics: false,
        }
    }
}

/// Threshold crossing direction of the spike detector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Polarity {
    Positive,
    Negative,
    Both,
}

/// How the spike detector estimates each channel's noise σ over its window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseEstimate {
    /// Mean and standard deviation (the paper's detector).
    #[default]
    Std,
    /// Median and σ = median(|x − median|) / 0.6745 (Quiroga, Nadasdy and Ben-Shaul 2004):
    /// robust to the spikes inside the window, which inflate the standard deviation.
    Median,
}

/// Spike detector (paper: mean and SD of the first 3000 dish states, threshold 3 SD).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Detector {
    /// Dish states used for each channel's mean and SD; no detection during them.
    pub window: u32,
    /// Threshold in standard deviations from the mean.
    pub threshold_sd: f64,
    pub polarity: Polarity,
    /// Noise estimate: `std` (mean, SD) or `median` (median, MAD / 0.6745).
    pub sd: NoiseEstimate,
    /// Blanking after each stimulus sample on a stimulated pad, ms: no detection there meanwhile
    /// (the pads that stimulate are the pads that record). 0 = off.
    pub blank_ms: f64,
    /// Subtract each stimulated pad's artefact, estimated online as gain × the known stimulus
    /// (least squares over the last second), before detection: works for continuous stimuli.
    pub artefact_subtraction: bool,
}

impl Default for Detector {
    fn default() -> Self {
        Self {
            window: 3000,
            threshold_sd: 3.0,
            polarity: Polarity::Positive,
            sd: NoiseEstimate::Std,
            blank_ms: 1.0,
            artefact_subtraction: true,
        }
    }
}

/// Activation vector: A ← A·e^(−β·Δt) + 1 at each spike, V = tanh(δ·A).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Activation {
    /// Decay rate β, 1/s (paper: 1).
    pub beta_per_s: f64,
    /// Normalisation δ (paper: 0.1).
    pub delta: f64,
}

impl Default for Activation {
    fn default() -> Self {
        Self {
            beta_per_s: 1.0,
            delta: 0.1,
        }
    }
}

/// Decoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Control {
    /// Decoder period, s (paper: 0.2).
    pub period_s: f64,
    /// The nearest template wins only when the next is farther by more than this.
    pub deadband: f64,
    /// Decoder templates: each is `value` on its pads and 0 elsewhere, and issues `command`.
    /// Two templates drive one axis (the paper's left/right); more drive more axes (the arm
    /// knows `left`, `right`, `up`, `down`).
    pub templates: Vec<TemplateSpec>,
}

/// One decoder template.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemplateSpec {
    pub name: String,
    /// The command it issues (default: its name).
    #[serde(default)]
    pub command: Option<String>,
    /// Pads at `value`: a pad set (`left`, `right`, `all`) or a list of electrode names.
    pub pads: PadSet,
    /// Activation on those pads (the paper: maximum, 1).
    #[serde(default = "one")]
    pub value: f64,
}

fn one() -> f64 {
    1.0
}

impl Default for Control {
    fn default() -> Self {
        let t = |name: &str| TemplateSpec {
            name: name.into(),
            command: None,
            pads: PadSet::Named(name.into()),
            value: 1.0,
        };
        Self {
            period_s: 0.2,
            deadband: 1.0,
            templates: vec![t("left"), t("right")],
        }
    }
}

/// Arm driver (`arm.driver`, `--arm`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ArmDriver {
    /// Simulated 6-DOF arm.
    Sim,
    /// Manus ARM over CAN.
    Manus,
    /// The Manus driver against the Manus emulator on an in-memory bus.
    #[serde(alias = "manus-sim")]
    ManusSim,
}

impl ArmDriver {
    /// The name `--arm` takes and summaries report.
    pub fn name(self) -> &'static str {
        match self {
            ArmDriver::Sim => "sim",
            ArmDriver::ManusSim => "manus-sim",
            ArmDriver::Manus => "manus",
        }
    }
}

/// The arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Arm {
    pub driver: ArmDriver,
    /// Base yaw speed while a left/right command is active, degrees per second.
    pub yaw_speed_deg_per_s: f64,
    /// Base yaw limits, degrees (left negative).
    pub yaw_min_deg: f64,
    pub yaw_max_deg: f64,
    /// The Manus ARM driver (`driver = "manus"` or `"manus_sim"`).
    pub manus: ManusArm,
}

/// Control box the Manus driver moves the arm in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ManusMode {
    /// Joint velocities (J1 is the base yaw).
    Joint,
    /// Cartesian velocities (base yaw estimated from X/Y).
    Cartesian,
}

/// Settings of the Manus ARM driver; the protocol's uncertain parts are here so they can be
/// set from a real arm (see the README's bring-up guide).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ManusArm {
    /// Nominal bus cycle, s (the emulator's period; measured on the arm by the driver).
    pub cycle_s: f64,
    /// Dead-man timeout: motion is zeroed when no command came for this long, s.
    pub deadman_s: f64,
    /// No 0x37F reply slot for this long is a lost link, s.
    pub link_timeout_s: f64,
    /// How long opening the arm waits for it to answer and be ready, s.
    pub connect_timeout_s: f64,
    pub mode: ManusMode,
    /// Joint speed of one protocol velocity unit, deg/s (undocumented; measure it).
    pub joint_deg_s_per_unit: f64,
    /// Joint speed ceiling in protocol units (below the protocol's maximum).
    pub max_joint_units: i8,
    /// Per axis: the arm's direction times this sign is the program's (right and up positive).
    pub axis_signs: [f64; 6],
}

impl Default for ManusArm {
    fn default() -> Self {
        Self {
            cycle_s: 0.060,
            deadman_s: 0.5,
            link_timeout_s: 0.5,
            connect_timeout_s: 2.0,
            mode: ManusMode::Joint,
            joint_deg_s_per_unit: 5.0,
            max_joint_units: 4,
            axis_signs: [1.0; 6],
        }
    }
}

impl Default for Arm {
    fn default() -> Self {
        Self {
            driver: ArmDriver::Sim,
            yaw_speed_deg_per_s: 10.0,
            yaw_min_deg: -90.0,
            yaw_max_deg: 90.0,
            manus: ManusArm::default(),
        }
    }
}

/// Camera source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraSource {
    /// Synthetic camera rendering the targets from the arm's pose.
    Sim,
    /// A folder of image files (PNG or JPEG), in name order, one per frame (`camera.path`).
    Dir,
    /// A V4L2 webcam (`camera.path`, e.g. /dev/video0; needs the `v4l` cargo feature).
    V4l,
}

/// Something the synthetic camera shows besides the red target: a disc of another colour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distractor {
    /// Azimuth seen from the arm base, degrees (left negative).
    pub azimuth_deg: f64,
    /// Elevation above the camera's axis, degrees.
    #[serde(default)]
    pub elevation_deg: f64,
    /// Angular diameter, degrees.
    #[serde(default = "default_target_size")]
    pub size_deg: f64,
    /// Colour, `[r, g, b]` 0–255.
    pub rgb: [u8; 3],
}

fn default_target_size() -> f64 {
    12.0
}

/// The gripper camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    pub source: CameraSource,
    /// Folder (`dir`) or device (`v4l`); unused by `sim`.
    pub path: Option<String>,
    pub width_px: u32,
    pub height_px: u32,
    /// Frames per second (of simulated time).
    pub fps: f64,
    /// Horizontal field of view, degrees.
    pub fov_deg: f64,
    /// Azimuth of the red target seen from the arm base, degrees (left negative).
    pub target_azimuth_deg: f64,
    /// Elevation of the red target above the camera's axis, degrees.
    pub target_elevation_deg: f64,
    /// Angular diameter of the red target, degrees.
    pub target_size_deg: f64,
    /// Colour of the red target, `[r, g, b]`.
    pub target_rgb: [u8; 3],
    /// Background colour, `[r, g, b]`.
    pub background_rgb: [u8; 3],
    /// Discs of other colours in the scene.
    pub distractors: Vec<Distractor>,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            source: CameraSource::Sim,
            path: None,
            width_px: 160,
            height_px: 120,
            fps: 30.0,
            fov_deg: 60.0,
            target_azimuth_deg: 30.0,
            target_elevation_deg: 0.0,
            target_size_deg: default_target_size(),
            target_rgb: [220, 30, 30],
            background_rgb: [90, 110, 100],
            distractors: Vec::new(),
        }
    }
}

/// Perception: which pads a camera frame stimulates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Perception {
    /// Red hues: from `hue_min_deg` to `hue_max_deg`, wrapping through 0° when min > max.
    pub hue_min_deg: f64,
    pub hue_max_deg: f64,
    /// Least saturation (0–1) and value (0–1) of a red pixel.
    pub min_saturation: f64,
    pub min_value: f64,
    /// A half of the image stimulates its pads (`left` / `right`) when at least this fraction
    /// of its pixels is red.
    pub min_fraction: f64,
}

impl Default for Perception {
    fn default() -> Self {
        Self {
            hue_min_deg: 340.0,
            hue_max_deg: 20.0,
            min_saturation: 0.5,
            min_value: 0.3,
            min_fraction: 0.005,
        }
    }
}

/// The closed loop (`culturesim loop`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClosedLoop {
    /// Length of a loop run, s (`--duration` overrides).
    pub duration_s: f64,
    /// Engine steps (ms) per batch: the loop's time grain. Smaller gives less latency and more
    /// per-batch overhead.
    pub batch_ms: u32,
}

impl Default for ClosedLoop {
    fn default() -> Self {
        Self {
            duration_s: 60.0,
            batch_ms: 10,
        }
    }
}

/// Engine choice (`run.engine`, `--engine`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum EngineChoice {
    Auto,
    Gpu,
    Cpu,
}

/// How the GPU engine compiles float arithmetic (`run.gpu_float`; see `engine::shader`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum GpuFloat {
    /// SPIR-V with `NoContraction` on every float operation (Vulkan passthrough): bit-identical
    /// to the CPU engine.
    Strict,
    /// The WGSL as the driver compiles it: may fuse multiply-adds; not bit-identical.
    Relaxed,
}

/// The run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Run {
    /// Seed of every random draw (plating, growth, noise); `--seed N` overrides it.
    pub seed: u64,
    /// Length of the run, s; absent = the length of the stimulus schedule.
    pub duration_s: Option<f64>,
    pub engine: EngineChoice,
    /// Steps per engine batch (one GPU submission and read-back per batch).
    pub batch_steps: u32,
    /// GPU float mode.
    pub gpu_float: GpuFloat,
    /// Most spikes kept per batch for the raster (counts stay exact beyond it); 0 = enough for
    /// a mean rate of 20 Hz (at least 65536).
    pub raster_capacity: u32,
}

impl Default for Run {
    fn default() -> Self {
        Self {
            seed: 1,
            duration_s: None,
            engine: EngineChoice::Auto,
            batch_steps: 100,
            gpu_float: GpuFloat::Strict,
            raster_capacity: 0,
        }
    }
}

impl Scene {
    /// This scene with the dish enlarged (same density, same everything else) so that about
    /// `neurons` cells survive plating; used by benchmarks. The electrode array stays centred.
    pub fn scaled_to_neurons(&self, neurons: usize) -> Scene {
        let mut scene = self.clone();
        let per_mm2 = self.plating.density_per_mm2 * self.plating.survival;
        if per_mm2 > 0.0 {
            let area_mm2 = neurons as f64 / per_mm2;
            let size_um = area_mm2.sqrt() * 1000.0;
            // Keep the dish a whole number of sites so the density is unchanged.
            let sites = (size_um / self.dish.site_um).round().max(1.0);
            scene.dish.size_um = sites * self.dish.site_um;
        }
        scene
    }
}

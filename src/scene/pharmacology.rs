//! Scene section of the drugs in the bath (`[pharmacology]`): concentrations present from the
//! start of the run, and a schedule of applications during it, as an experimenter adds a drug
//! to the medium. Concentrations are µM, TTX nM (the units the literature quotes them in). What
//! each concentration does — the dose–response curves and the fraction of each conductance left
//! at a time — is in [`crate::pharmacology`].
//!
//! ```toml
//! [pharmacology]
//! bicuculline_um = 10.0          # from 0 s on
//!
//! [[pharmacology.applications]]
//! drug = "cnqx"                  # bicuculline, cnqx, apv or ttx
//! concentration = 10.0           # µM (TTX: nM)
//! start_s = 60.0
//! wash_in_s = 30.0               # 0 = a step
//! ```
//!
//! **Schedule.** From `start_s` an application moves its drug's concentration linearly from
//! the level it has at `start_s` to `concentration` over `wash_in_s` (0: at once), and it stays
//! there until the drug's next application; `concentration = 0` washes the drug out. The
//! applications of one drug must not overlap: each starts once the previous one's wash-in has
//! ended (touching is allowed; they may be listed in any order). Validation (in `validate/`)
//! refuses a start before 0 s, an overlap, a negative or non-finite concentration and one above
//! [`MAX_CONCENTRATION_UM`] / [`MAX_CONCENTRATION_NM`], each naming its key.

use serde::{Deserialize, Serialize};

/// Highest concentration of a µM drug the scene accepts, µM (1 mM: far beyond full block).
pub const MAX_CONCENTRATION_UM: f64 = 1000.0;
/// Highest TTX concentration the scene accepts, nM (10 µM: far beyond full block).
pub const MAX_CONCENTRATION_NM: f64 = 10_000.0;

/// The drugs in the bath, all absent (0) by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Pharmacology {
    /// Bicuculline (GABA_A antagonist: the inhibitory synapses) from the start, µM.
    pub bicuculline_um: f64,
    /// CNQX (AMPA antagonist: the fast excitatory component) from the start, µM.
    pub cnqx_um: f64,
    /// APV / D-AP5 (NMDA antagonist: the slow excitatory component) from the start, µM.
    pub apv_um: f64,
    /// Tetrodotoxin (sodium channel block: no action potentials) from the start, nM.
    pub ttx_nm: f64,
    /// Drugs added (or washed out) during the run; see the module doc for the schedule.
    pub applications: Vec<Application>,
}

/// A drug of `[pharmacology]`; the order is that of [`Pharmacology::concentrations_at`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Drug {
    Bicuculline,
    Cnqx,
    Apv,
    Ttx,
}

impl Drug {
    /// Every drug, in the order of [`Pharmacology::concentrations_at`].
    pub const ALL: [Drug; 4] = [Drug::Bicuculline, Drug::Cnqx, Drug::Apv, Drug::Ttx];

    /// Position in [`Drug::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The name a scene writes (`drug = "cnqx"`).
    pub fn name(self) -> &'static str {
        match self {
            Drug::Bicuculline => "bicuculline",
            Drug::Cnqx => "cnqx",
            Drug::Apv => "apv",
            Drug::Ttx => "ttx",
        }
    }

    /// The unit of its concentrations: µM, TTX nM.
    pub fn unit(self) -> &'static str {
        match self {
            Drug::Ttx => "nM",
            _ => "µM",
        }
    }

    /// The `[pharmacology]` key of its concentration from the start.
    pub fn key(self) -> &'static str {
        match self {
            Drug::Bicuculline => "bicuculline_um",
            Drug::Cnqx => "cnqx_um",
            Drug::Apv => "apv_um",
            Drug::Ttx => "ttx_nm",
        }
    }

    /// The highest concentration a scene may give it, in its unit.
    pub fn max_concentration(self) -> f64 {
        match self {
            Drug::Ttx => MAX_CONCENTRATION_NM,
            _ => MAX_CONCENTRATION_UM,
        }
    }
}

impl std::fmt::Display for Drug {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One application: from `start_s`, `drug` moves linearly to `concentration` over `wash_in_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Application {
    pub drug: Drug,
    /// The concentration reached, in the drug's unit (µM; TTX nM); 0 washes it out.
    pub concentration: f64,
    /// When the application starts, s from the start of the run (≥ 0).
    pub start_s: f64,
    /// How long the concentration takes to reach `concentration`, s (0, the default: a step).
    #[serde(default)]
    pub wash_in_s: f64,
}

impl Pharmacology {
    /// A notice for each application that starts at or after `duration_s`, the end of the run:
    /// valid (a longer run would reach it), but it never acts in this one.
    pub fn late_applications(&self, duration_s: f64) -> Vec<String> {
        self.applications
            .iter()
            .enumerate()
            .filter(|(_, a)| a.start_s >= duration_s)
            .map(|(i, a)| {
                format!(
                    "pharmacology.applications.{i}: {} starts at {} s, when the run ({duration_s} \
                     s) is over: it has no effect on this run",
                    a.drug, a.start_s
                )
            })
            .collect()
    }

    /// The concentration of `drug` from the start of the run, in its unit.
    pub fn initial(&self, drug: Drug) -> f64 {
        *self.initial_key(drug)
    }

    /// The key (field) holding the concentration of `drug` from the start of the run.
    pub fn initial_key(&self, drug: Drug) -> &f64 {
        match drug {
            Drug::Bicuculline => &self.bicuculline_um,
            Drug::Cnqx => &self.cnqx_um,
            Drug::Apv => &self.apv_um,
            Drug::Ttx => &self.ttx_nm,
        }
    }

    /// The applications of `drug` with their index in `applications`, in start order.
    pub fn applications_of(&self, drug: Drug) -> Vec<(usize, &Application)> {
        let mut apps: Vec<(usize, &Application)> = self
            .applications
            .iter()
            .enumerate()
            .filter(|(_, a)| a.drug == drug)
            .collect();
        // Stable: equal starts (an error validation reports) keep their listed order.
        apps.sort_by(|a, b| a.1.start_s.total_cmp(&b.1.start_s));
        apps
    }
}

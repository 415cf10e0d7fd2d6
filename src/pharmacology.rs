//! Pharmacology: what the drugs of a scene's `[pharmacology]` do. Each drug blocks one
//! conductance through a Hill dose–response curve with a published IC50 and Hill coefficient;
//! [`Pharmacology::conductances_at`] gives the fraction of each conductance left at a time of
//! the run, from the concentrations [`Pharmacology::concentrations_at`] follows through the
//! schedule (see [`crate::scene::Pharmacology`] for its rules). Concentrations µM, TTX nM;
//! times s.
//!
//! | drug | target | IC50 | Hill | source |
//! |---|---|---|---|---|
//! | bicuculline | GABA_A (inhibitory synapses) | 2 µM | 1 | secondary summaries, 1.7–3 µM \[S\]; Hill 1 [from memory, not re-checked] |
//! | CNQX | AMPA (fast excitatory) | 0.3 µM | 1 | Honoré et al. 1988, Science 241:701, as quoted \[S\]; Hill 1 [from memory, not re-checked] |
//! | D-AP5 (APV) | NMDA (slow excitatory) | 3.7 µM | 1 | Lodge et al. 1988, Br J Pharmacol 95:957, as quoted \[S\]; Hill 1 [from memory, not re-checked] |
//! | TTX | TTX-sensitive Na⁺ channels (Nav1.2) | 7.8 nM | 1 | Rosker et al. 2007, Am J Physiol Cell Physiol 293:C783 \[V\]; Hill 1: one toxin molecule blocks one channel (Hille 1968, J Gen Physiol 51:199 \[V, abstract\]) |
//!
//! Tags: \[V\] read in the source's abstract, \[S\] a secondary summary citing it. Each curve is fitted under its own conditions (agonist
//! concentration, preparation): bicuculline, CNQX and D-AP5 are competitive, so their apparent
//! IC50 rises with the transmitter concentration. This module states the curves; how a blocked
//! fraction enters the neuron model is the engines' business.

use crate::scene::{Drug, Pharmacology};

/// A Hill dose–response curve of an antagonist, concentrations in the drug's unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoseResponse {
    /// Concentration leaving half the response, in the drug's unit (µM; TTX nM).
    pub ic50: f64,
    /// Hill coefficient: the steepness (1 = one molecule per receptor).
    pub hill: f64,
}

impl DoseResponse {
    /// The fraction of the response left at concentration `c`: 1 / (1 + (c/IC50)^hill); 1 at
    /// c = 0 (and for a concentration that is not positive), 0.5 at the IC50, falling to 0.
    pub fn remaining(&self, c: f64) -> f64 {
        if c.is_nan() || c <= 0.0 {
            return 1.0;
        }
        1.0 / (1.0 + (c / self.ic50).powf(self.hill))
    }
}

/// Bicuculline at GABA_A receptors: IC50 2 µM, Hill 1. Secondary summaries give 1–3 µM
/// ("a competitive … inhibitor of GABAA-induced currents with an IC50 of 1–3 µM"), an EC50 of
/// 3 µM, and 1.7 µM at the GABA_A receptors of mouse retinal horizontal cells [S; the primary
/// papers not re-read]. Hill 1 [from memory, not re-checked]: a competitive antagonist at one
/// site.
pub const BICUCULLINE: DoseResponse = DoseResponse {
    ic50: 2.0,
    hill: 1.0,
};

/// CNQX at AMPA receptors: IC50 0.3 µM (and 1.5 µM at kainate receptors), Honoré T, Davies SN,
/// Drejer J et al. 1988, "Quinoxalinediones: potent competitive non-NMDA glutamate receptor
/// antagonists", Science 241:701–703, as a secondary summary citing it quotes the values \[S\];
/// from receptor binding [from memory, not re-checked]. Hill 1 [from memory, not re-checked].
pub const CNQX: DoseResponse = DoseResponse {
    ic50: 0.3,
    hill: 1.0,
};

/// D-AP5 (APV) at NMDA receptors: IC50 3.7 ± 0.32 µM against 40 µM NMDA in the rat cortical
/// wedge, Lodge D, Davies SN, Jones MG et al. 1988, "A comparison between the in vivo and in
/// vitro activity of five potent and competitive NMDA antagonists", Br J Pharmacol 95:957–965
/// (PMID 2905186), as a secondary summary quotes it \[S\]. Hill 1 [from memory, not re-checked].
pub const APV: DoseResponse = DoseResponse {
    ic50: 3.7,
    hill: 1.0,
};

/// Tetrodotoxin at Nav1.2, the main sodium channel of cortical neurons: IC50 7.8 ± 1.3 nM
/// (Nav1.3 2.8, Nav1.6 3.8, Nav1.7 5.5 nM), Rosker C et al. 2007, "The TTX metabolite
/// 4,9-anhydro-TTX is a highly specific blocker of the Nav1.6 voltage-dependent sodium
/// channel", Am J Physiol Cell Physiol 293:C783–C789 (PMID 17522141), Xenopus oocytes [V,
/// abstract]. It agrees with the 7–10 nM at which TTX silences rat cortical cultures on MEAs
/// (Kasteel & Westerink, Toxicology Letters \[S\]). Hill 1: "one toxin molecule" binding
/// blocks one channel, apparent dissociation constant about 1 nM (Hille 1968, J Gen Physiol
/// 51:199, frog node \[V, abstract\]; a later frog-node study fitted 1.74 on the fast current
/// \[S\]).
pub const TTX: DoseResponse = DoseResponse {
    ic50: 7.8,
    hill: 1.0,
};

/// The published curve of `drug` (see the module table for the sources).
pub fn dose_response(drug: Drug) -> DoseResponse {
    match drug {
        Drug::Bicuculline => BICUCULLINE,
        Drug::Cnqx => CNQX,
        Drug::Apv => APV,
        Drug::Ttx => TTX,
    }
}

/// Fraction of each conductance left at time t (1 = unblocked).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conductances {
    /// GABA_A: the inhibitory synapses (bicuculline).
    pub gaba_a: f64,
    /// AMPA: the fast excitatory component (CNQX).
    pub ampa: f64,
    /// NMDA: the slow excitatory component (APV).
    pub nmda: f64,
    /// Voltage-gated sodium channels: action potentials (TTX).
    pub sodium: f64,
}

impl Pharmacology {
    /// Each drug's concentration at `t_s` seconds into the run, in [`Drug::ALL`] order
    /// (bicuculline, CNQX, APV µM; TTX nM): the concentration from the start, then each
    /// application in turn (a linear wash-in from the level at its start, then held).
    pub fn concentrations_at(&self, t_s: f64) -> [f64; 4] {
        Drug::ALL.map(|drug| {
            let mut level = self.initial(drug);
            for (_, a) in self.applications_of(drug) {
                if t_s < a.start_s {
                    break;
                }
                let into = t_s - a.start_s;
                level = if a.wash_in_s > 0.0 && into < a.wash_in_s {
                    level + (a.concentration - level) * (into / a.wash_in_s)
                } else {
                    a.concentration
                };
            }
            level
        })
    }

    /// The fraction of each conductance left at `t_s` seconds into the run.
    pub fn conductances_at(&self, t_s: f64) -> Conductances {
        let [bic, cnqx, apv, ttx] = self.concentrations_at(t_s);
        Conductances {
            gaba_a: BICUCULLINE.remaining(bic),
            ampa: CNQX.remaining(cnqx),
            nmda: APV.remaining(apv),
            sodium: TTX.remaining(ttx),
        }
    }

    /// No applications: the concentrations (and conductances) are the same all run long.
    pub fn is_constant(&self) -> bool {
        self.applications.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Application;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn every_curve_leaves_half_at_its_ic50_and_all_at_zero() {
        for drug in Drug::ALL {
            let d = dose_response(drug);
            assert!(close(d.remaining(d.ic50), 0.5), "{drug}");
            assert_eq!(d.remaining(0.0), 1.0, "{drug}");
            // Monotone, strictly, from 0 towards full block.
            let mut last = 1.0;
            for k in 1..200 {
                let r = d.remaining(d.ic50 * k as f64 * 0.05);
                assert!(r < last && r > 0.0, "{drug} at {k}: {r} after {last}");
                last = r;
            }
            assert!(d.remaining(d.ic50 * 1e6) < 1e-5, "{drug}");
        }
    }

    #[test]
    fn the_hill_coefficient_sets_the_slope() {
        // Hill 1: at 3 × IC50, 1/(1 + 3) is left; at IC50/3, 3/4.
        for drug in Drug::ALL {
            let d = dose_response(drug);
            assert_eq!(d.hill, 1.0, "{drug}");
            assert!(close(d.remaining(3.0 * d.ic50), 0.25), "{drug}");
            assert!(close(d.remaining(d.ic50 / 3.0), 0.75), "{drug}");
        }
        // Hill 2 is steeper on both sides of the same midpoint.
        let steep = DoseResponse {
            ic50: 2.0,
            hill: 2.0,
        };
        assert!(close(steep.remaining(2.0), 0.5));
        assert!(close(steep.remaining(6.0), 0.1));
        assert!(close(steep.remaining(2.0 / 3.0), 0.9));
    }

    #[test]
    fn published_values_are_the_documented_ones() {
        let got = Drug::ALL.map(|d| dose_response(d).ic50);
        assert_eq!(got, [2.0, 0.3, 3.7, 7.8]);
    }

    fn app(drug: Drug, concentration: f64, start_s: f64, wash_in_s: f64) -> Application {
        Application {
            drug,
            concentration,
            start_s,
            wash_in_s,
        }
    }

    #[test]
    fn no_drug_blocks_nothing() {
        let p = Pharmacology::default();
        assert!(p.is_constant());
        assert_eq!(p.concentrations_at(12.0), [0.0; 4]);
        let all = Conductances {
            gaba_a: 1.0,
            ampa: 1.0,
            nmda: 1.0,
            sodium: 1.0,
        };
        assert_eq!(p.conductances_at(0.0), all);
    }

    #[test]
    fn a_step_application_takes_effect_at_its_start() {
        let p = Pharmacology {
            bicuculline_um: 2.0,
            applications: vec![app(Drug::Ttx, 7.8, 10.0, 0.0)],
            ..Default::default()
        };
        assert!(!p.is_constant());
        assert_eq!(p.concentrations_at(9.999), [2.0, 0.0, 0.0, 0.0]);
        assert_eq!(p.concentrations_at(10.0), [2.0, 0.0, 0.0, 7.8]);
        let g = p.conductances_at(100.0);
        assert!(close(g.gaba_a, 0.5) && close(g.sodium, 0.5), "{g:?}");
        assert_eq!((g.ampa, g.nmda), (1.0, 1.0));
    }

    #[test]
    fn a_wash_in_ramps_linearly_from_the_level_at_its_start() {
        // CNQX from 1 µM at the start to 10 µM over 30 s from 60 s.
        let p = Pharmacology {
            cnqx_um: 1.0,
            applications: vec![app(Drug::Cnqx, 10.0, 60.0, 30.0)],
            ..Default::default()
        };
        let cnqx = |t| p.concentrations_at(t)[Drug::Cnqx.index()];
        assert_eq!(cnqx(59.0), 1.0);
        assert_eq!(cnqx(60.0), 1.0);
        assert!(close(cnqx(75.0), 5.5), "midway: {}", cnqx(75.0));
        assert!(close(cnqx(82.5), 7.75));
        assert_eq!(cnqx(90.0), 10.0);
        assert_eq!(cnqx(1e6), 10.0);
    }

    #[test]
    fn two_drugs_and_a_second_application_follow_their_own_schedules() {
        // Listed out of order on purpose: APV on at 10 s, then washed out from 100 s over 20 s;
        // bicuculline stepped in at 50 s.
        let p = Pharmacology {
            applications: vec![
                app(Drug::Apv, 0.0, 100.0, 20.0),
                app(Drug::Bicuculline, 20.0, 50.0, 0.0),
                app(Drug::Apv, 50.0, 10.0, 10.0),
            ],
            ..Default::default()
        };
        let at = |t| p.concentrations_at(t);
        assert_eq!(at(0.0), [0.0; 4]);
        assert!(close(at(15.0)[2], 25.0));
        assert_eq!(at(20.0), [0.0, 0.0, 50.0, 0.0]);
        assert_eq!(at(50.0), [20.0, 0.0, 50.0, 0.0]);
        assert_eq!(at(100.0)[2], 50.0);
        assert!(close(at(110.0)[2], 25.0), "washing out: {:?}", at(110.0));
        assert_eq!(at(120.0), [20.0, 0.0, 0.0, 0.0]);
        let g = p.conductances_at(110.0);
        assert!(close(g.nmda, APV.remaining(25.0)));
        assert!(close(g.gaba_a, BICUCULLINE.remaining(20.0)));
        assert_eq!((g.ampa, g.sodium), (1.0, 1.0));
    }
}

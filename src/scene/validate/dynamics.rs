//! Checks of the slow dynamics: plasticity per class, the NMDA-like and adaptation currents,
//! pacemakers, and what the sodium block needs.

use super::Checker;
use crate::limits::MAX_TAU_MS;
use crate::scene::{NeuronModel, Scene};

/// Largest adaptation step or pacemaker drive, in input-current units per ms (a cell's
/// threshold current is a few units; beyond this a value is a typo, not a culture).
const MAX_CURRENT: f64 = 1000.0;

/// The STDP windows, ms: at least a step, and at most a quarter of the engines' window of
/// `STDP_WINDOW` steps (pairs farther apart are not counted; e^(−4) ≈ 2 % is where it cuts).
const MIN_STDP_TAU_MS: f64 = 1.0;
const MAX_STDP_TAU_MS: f64 = crate::limits::STDP_WINDOW as f64 / 4.0;
/// The plastic weights' bound, input-current units: above 0, and within the fixed-point range
/// with room for a spike's sum (2¹⁵ units is 2³¹ in 2⁻¹⁶).
const MIN_STDP_W_MAX: f64 = 1e-3;
const MAX_STDP_W_MAX: f64 = 1000.0;

/// A time constant of the shared decay table: 0 (none) to [`MAX_TAU_MS`].
fn tau(c: &mut Checker, v: &f64, zero_ok: bool) {
    if !c.finite(v) {
        return;
    }
    if *v < 0.0 || (!zero_ok && *v == 0.0) || *v > MAX_TAU_MS {
        let lo = if zero_ok { "0" } else { "more than 0" };
        c.fail(
            v,
            format!("must be {lo} to {MAX_TAU_MS} ms (the decay table's range), got {v}"),
        );
    }
}

pub(super) fn check_dynamics(c: &mut Checker, s: &Scene) {
    let p = &s.plasticity;
    for tm in [&p.ee, &p.ei, &p.ie, &p.ii] {
        if c.finite(&tm.u) && !(tm.u > 0.0 && tm.u <= 1.0) {
            c.fail(&tm.u, format!("must be in (0, 1], got {}", tm.u));
        }
        tau(c, &tm.tau_rec_ms, true);
        tau(c, &tm.tau_fac_ms, true);
    }
    let st = &p.stdp;
    c.within(&st.a_plus, 0.0, 1.0);
    c.within(&st.a_minus, 0.0, 1.0);
    for tau in [&st.tau_plus_ms, &st.tau_minus_ms] {
        c.within(tau, MIN_STDP_TAU_MS, MAX_STDP_TAU_MS);
    }
    c.within(&st.w_max, MIN_STDP_W_MAX, MAX_STDP_W_MAX);
    c.within(&st.scaling_target_hz, 0.01, 1000.0);
    c.within(&st.scaling_tau_s, 0.001, 1e6);
    c.within(&st.scaling_period_s, 0.001, 1e4);
    c.within(&st.scaling_gain, 0.0, 1.0);
    let sy = &s.synapses;
    if c.finite(&sy.nmda_fraction) && !(0.0..1.0).contains(&sy.nmda_fraction) {
        c.fail(
            &sy.nmda_fraction,
            format!("must be in [0, 1), got {}", sy.nmda_fraction),
        );
    }
    tau(c, &sy.nmda_tau_ms, false);
    let n = &s.neurons;
    c.within(&n.adaptation_step, 0.0, MAX_CURRENT);
    tau(c, &n.adaptation_tau_ms, false);
    c.probability(&n.adaptation_jitter);
    c.probability(&n.pacemaker_fraction);
    c.within(&n.pacemaker_bias, -MAX_CURRENT, MAX_CURRENT);
    let ph = &s.pharmacology;
    let ttx = ph.ttx_nm > 0.0
        || ph
            .applications
            .iter()
            .any(|a| a.drug == crate::scene::Drug::Ttx);
    if ttx && n.model == NeuronModel::Lif {
        let model = c.key(&n.model);
        c.fail(
            &ph.ttx_nm,
            format!(
                "TTX acts on the Izhikevich model's sodium (regenerative) term; the LIF model \
                 has none: use {model} = \"izhikevich\""
            ),
        );
    }
}

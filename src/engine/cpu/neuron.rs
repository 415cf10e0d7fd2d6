//! The neuron update of one block of `integrate` (the engine's vectorised form): one
//! branch-free pass per block over the input, the slow currents and the Izhikevich or LIF step,
//! monomorphised for what the step has (stimulation, bias currents, the sodium block, the
//! model), so every loop vectorises. The shader's statements, with selects for branches; the unit
//! test in `integrate.rs` holds it, through `integrate`, to `integrate_one` bit for bit.

use super::NeuronSoa;
use super::release::sodium;
use crate::engine::{
    CURRENT_SCALE, IZH_K0, IZH_K1, IZH_K2, MODEL_LIF, STATE_LIMIT, SimParams, StepParams, V_PEAK,
    flush_slow,
};

/// One block's slices of state, this step's ring slots and direct input, and flags.
pub(super) struct Lanes<'a> {
    pub(super) v: &'a mut [f32],
    pub(super) u: &'a mut [f32],
    pub(super) adapt: &'a mut [f32],
    pub(super) nmda: &'a mut [f32],
    pub(super) ring_e: &'a mut [i32],
    pub(super) ring_i: &'a mut [i32],
    pub(super) direct: &'a mut [i32],
    pub(super) flags: &'a mut [u8],
}

/// [`update`] for the step's model and sodium block.
#[inline(always)]
pub(super) fn by_model<const STIM: bool, const BIAS: bool, const SLOW: bool, const RING: bool>(
    sim: &SimParams,
    stp: &StepParams,
    p: &NeuronSoa,
    g: usize,
    noise: &[f32],
    l: Lanes,
) {
    if sim.model == MODEL_LIF {
        update::<STIM, BIAS, SLOW, RING, false, true>(sim, stp, p, g, noise, l)
    } else if stp.g_na < 1.0 {
        update::<STIM, BIAS, SLOW, RING, true, false>(sim, stp, p, g, noise, l)
    } else {
        update::<STIM, BIAS, SLOW, RING, false, false>(sim, stp, p, g, noise, l)
    }
}

/// One block's neuron update in one branch-free pass (so it vectorises): the input (ring
/// slots read and cleared; the direct input only on a stimulated step, `STIM`, and the bias
/// only where a cell has one, `BIAS` — the shader adds their zeros, which leaves the same bits,
/// as the input is never −0), the slow currents (only with `SLOW`: without it both are +0 and
/// stay so — no cell has an adaptation step and the NMDA gain is 0 — so adding, decaying and
/// storing them would leave every bit as it is, and they are not touched; without `RING` the
/// block's ring cells are all 0 — `deliver` marked none of them — and are taken as 0 without
/// being read or cleared: the same operations on the same values), one Izhikevich
/// (`SODIUM`: with the sodium block) or LIF step, and the flags. What a spike or a fault
/// changes in the cell itself (the Izhikevich reset, the adaptation step, the slow currents
/// cleared) is left to [`reset`], which `scan` runs on the few flagged cells: so this pass
/// never reads c, d or the adaptation step, and the recorded voltage (`v_out`, which is
/// V_PEAK after a spike and v otherwise) is not stored here either (see `integrate`).
#[inline(always)]
fn update<
    const STIM: bool,
    const BIAS: bool,
    const SLOW: bool,
    const RING: bool,
    const SODIUM: bool,
    const LIF: bool,
>(
    sim: &SimParams,
    stp: &StepParams,
    p: &NeuronSoa,
    g: usize,
    noise: &[f32],
    l: Lanes,
) {
    let m = l.v.len();
    let (a, b) = (&p.a[g..g + m], &p.b[g..g + m]);
    let bias = &p.bias[g..g + m];
    let block = 1.0 - stp.g_na;
    let Lanes {
        v,
        u,
        adapt,
        nmda,
        ring_e,
        ring_i,
        direct,
        flags,
    } = l;
    for k in 0..m {
        let (e, i) = if RING { (ring_e[k], ring_i[k]) } else { (0, 0) };
        let exc = e as f32 * (1.0 / CURRENT_SCALE);
        let inh = i as f32 * (1.0 / CURRENT_SCALE);
        if RING {
            ring_e[k] = 0;
            ring_i[k] = 0;
        }
        let mut cur = exc * stp.g_ampa;
        let (nmda_k, adapt_k) = if SLOW {
            (
                flush_slow(nmda[k] * sim.nmda_decay + exc * stp.g_nmda),
                flush_slow(adapt[k] * sim.adapt_decay),
            )
        } else {
            (0.0, 0.0)
        };
        if SLOW {
            cur += nmda_k;
        }
        cur += inh * stp.g_gaba;
        if STIM {
            cur += direct[k] as f32 * (1.0 / CURRENT_SCALE);
            direct[k] = 0;
        }
        if BIAS {
            cur += bias[k];
        }
        if SLOW {
            cur -= adapt_k;
        }
        cur += noise[k];
        let (nv, nu, fl) = if LIF {
            lif(sim, v[k], u[k], cur)
        } else {
            izhikevich::<SODIUM>(v[k], u[k], a[k], b[k], cur, block)
        };
        v[k] = nv;
        u[k] = nu;
        flags[k] = fl as u8;
        if SLOW {
            adapt[k] = adapt_k;
            nmda[k] = nmda_k;
        }
    }
}

/// One Izhikevich 2003 step of one neuron before its reset: returns (v, u, flags) with flags
/// bit 0 = spiked (v ≥ V_PEAK), bit 1 = fault (state left the finite range). The caller resets
/// a flagged cell ([`reset`]: after a spike v = c, u += d; after a fault v = c, u = b·c). The
/// shader's Izhikevich branch with selects for branches, so loops over it vectorise; with
/// `SODIUM_BLOCK`, the regenerative part of the quadratic is scaled by 1 − `block`.
#[inline(always)]
fn izhikevich<const SODIUM_BLOCK: bool>(
    v: f32,
    u: f32,
    a: f32,
    b: f32,
    current: f32,
    block: f32,
) -> (f32, f32, u32) {
    let mut v = v;
    let mut u = u;
    if SODIUM_BLOCK {
        v = v + 0.5
            * (((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current) - block * sodium(v));
        v = v + 0.5
            * (((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current) - block * sodium(v));
    } else {
        v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
        v = v + 0.5 * ((((IZH_K2 * v) * v + IZH_K1 * v) + IZH_K0 - u) + current);
    }
    u = u + a * (b * v - u);
    let finite = v.abs() < STATE_LIMIT && u.abs() < STATE_LIMIT;
    let fault = !finite;
    let spiked = v >= V_PEAK && !fault;
    (v, u, spiked as u32 | ((fault as u32) << 1))
}

/// What a spike or a fault changes in the cell itself, for one flagged cell (`flag` from
/// [`update`]): the Izhikevich reset (after a spike v = c, u = u + d; after a fault v = c,
/// u = b·c; an LIF cell's step already reset it), and, with `slow`, the adaptation step on a
/// spike and both slow currents cleared on a fault. `i` indexes the parameters, `k` the
/// state slices. The same IEEE operations on the same values as the shader's selects.
#[inline]
pub(super) fn reset(
    p: &NeuronSoa,
    lif_model: bool,
    slow: bool,
    cell: &mut Cell,
    i: usize,
    k: usize,
    flag: u8,
) {
    let fault = flag & 2 != 0;
    if !lif_model {
        cell.v[k] = p.c[i];
        cell.u[k] = if fault {
            p.b[i] * p.c[i]
        } else {
            cell.u[k] + p.d[i]
        };
    }
    if slow {
        if fault {
            cell.adapt[k] = 0.0;
            cell.nmda[k] = 0.0;
        } else {
            cell.adapt[k] += p.adapt_step[i];
        }
    }
}

/// The state slices [`reset`] changes: a range of cells' v, u, adaptation and NMDA-like
/// current.
pub(super) struct Cell<'a> {
    pub(super) v: &'a mut [f32],
    pub(super) u: &'a mut [f32],
    pub(super) adapt: &'a mut [f32],
    pub(super) nmda: &'a mut [f32],
}

/// One LIF step; `u` holds the refractory steps left. Returns (v, u, flags), the reset done; the
/// shader's LIF branch with selects, so loops over it vectorise.
#[inline(always)]
fn lif(sim: &SimParams, v: f32, u: f32, current: f32) -> (f32, f32, u32) {
    let refractory = u > 0.0;
    let nv = sim.lif_v_rest + (v - sim.lif_v_rest) * sim.lif_decay + current * sim.lif_gain;
    let finite = nv.abs() < STATE_LIMIT;
    let fault = !refractory && !finite;
    let spiked = !refractory && !fault && nv >= sim.lif_v_threshold;
    let quiet = refractory | fault | spiked;
    let out_v = if quiet { sim.lif_v_reset } else { nv };
    let out_u = if refractory {
        u - 1.0
    } else if spiked {
        sim.lif_refractory as f32
    } else {
        0.0
    };
    (out_v, out_u, spiked as u32 | ((fault as u32) << 1))
}

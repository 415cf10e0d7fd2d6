//! Kernel 4 on the CPU, mirroring `shaders/readout.wgsl`: each pad's voltage, the
//! distance-weighted sum of nearby neurons' recorded membrane voltage (`v_out`, mV; a spike's
//! +30 mV peak on its step), accumulated in fixed point (2⁻¹⁰ mV) so the sum does not depend on
//! the order of the entries.

use crate::engine::{READOUT_SCALE, ReadoutEntry, SimParams, StepParams, V_PEAK};

/// Kernel 4: pad voltages. GPU twin: `shaders/readout.wgsl`; arguments in its binding order
/// (sim, stp, state, readout_ptr, readout_entries, pad_out).
pub fn readout(
    sim: &SimParams,
    step: &StepParams,
    state: &[f32],
    readout_ptr: &[u32],
    readout_entries: &[ReadoutEntry],
    pad_out: &mut [i32],
) {
    let n = sim.n_neurons as usize;
    // The `state` binding holds v, u, v_out, n each.
    let v_out = &state[2 * n..3 * n];
    pad_sums(sim, step, readout_ptr, readout_entries, pad_out, |i| {
        v_out[i]
    });
}

/// [`readout`] as the CPU engine runs it: the same sums, from each cell's v after the step's
/// reset and its flag instead of the stored recorded voltage, which is V_PEAK after a spike
/// (flag 1) and v otherwise (after a fault v is c, which the shader records then). The engine
/// then stores no recorded voltage while it steps (`IntegrateWork::complete_v_out`).
pub(crate) fn readout_lean(
    sim: &SimParams,
    step: &StepParams,
    v: &[f32],
    flags: &[u8],
    readout_ptr: &[u32],
    readout_entries: &[ReadoutEntry],
    pad_out: &mut [i32],
) {
    pad_sums(sim, step, readout_ptr, readout_entries, pad_out, |i| {
        recorded(v[i], flags[i])
    });
}

/// Every pad's sum of its entries' terms into this step's row of `pad_out`, with neuron i's
/// recorded voltage `v_out(i)`.
#[inline(always)]
fn pad_sums(
    sim: &SimParams,
    step: &StepParams,
    readout_ptr: &[u32],
    readout_entries: &[ReadoutEntry],
    pad_out: &mut [i32],
    v_out: impl Fn(usize) -> f32,
) {
    let base = step.batch_step as usize * sim.n_pads as usize;
    for p in 0..sim.n_pads as usize {
        let mut acc = 0i32;
        for e in &readout_entries[readout_ptr[p] as usize..readout_ptr[p + 1] as usize] {
            acc = acc.wrapping_add(term(v_out(e.neuron as usize), e.weight));
        }
        pad_out[base + p] = acc;
    }
}

/// The recorded voltage of a cell with voltage `v` after the step's reset and flag `flag`.
#[inline(always)]
pub(crate) fn recorded(v: f32, flag: u8) -> f32 {
    if flag == 1 { V_PEAK } else { v }
}

/// One entry's share of its pad's sum, in fixed point.
#[inline(always)]
fn term(v_out: f32, weight: f32) -> i32 {
    (v_out * weight * READOUT_SCALE) as i32
}

/// The readout entries split at neuron `mid`: each half's entries per pad, so that each thread
/// of a split step sums the pads over its own cells ([`ReadoutHalves::part`]). The two partial
/// sums add up to [`readout`]'s bit for bit: wrapping integer sums do not depend on the order.
#[derive(Debug, Clone)]
pub struct ReadoutHalves {
    pub(crate) mid: usize,
    ptr: [Vec<u32>; 2],
    entries: [Vec<ReadoutEntry>; 2],
}

impl ReadoutHalves {
    pub fn new(readout_ptr: &[u32], readout_entries: &[ReadoutEntry], mid: usize) -> Self {
        let mut ptr = [vec![0u32], vec![0u32]];
        let mut entries: [Vec<ReadoutEntry>; 2] = Default::default();
        for w in readout_ptr.windows(2) {
            for e in &readout_entries[w[0] as usize..w[1] as usize] {
                entries[(e.neuron as usize >= mid) as usize].push(*e);
            }
            for h in 0..2 {
                ptr[h].push(entries[h].len() as u32);
            }
        }
        ReadoutHalves { mid, ptr, entries }
    }

    /// Half `h`'s partial sum of every pad into `out`, from the voltages `v` after the step's
    /// reset and the flags of its cells (neurons `first..`), as `readout_lean` reads them.
    pub fn part(&self, h: usize, v: &[f32], flags: &[u8], first: usize, out: &mut Vec<i32>) {
        let (ptr, entries) = (&self.ptr[h], &self.entries[h]);
        out.clear();
        out.extend(ptr.windows(2).map(|w| {
            entries[w[0] as usize..w[1] as usize]
                .iter()
                .fold(0i32, |acc, e| {
                    let k = e.neuron as usize - first;
                    acc.wrapping_add(term(recorded(v[k], flags[k]), e.weight))
                })
        }));
    }
}

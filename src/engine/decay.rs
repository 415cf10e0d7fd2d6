//! The one table of exponential decays both engines use: e^(−Δ/τ) for an integer number of steps
//! Δ, never a transcendental function on the device. Each time constant has a slot of
//! [`DECAY_SLOT_LEN`] f32 values, computed once on the host in f64 and rounded: first
//! e^(−j/τ) for j = 0…1023 (`lo`), then e^(−1024·m/τ) for m = 0…255 (`hi`); a decay over Δ < 2¹⁸
//! steps is `hi[Δ >> 10] · lo[Δ & 1023]` (one f32 product, the same in Rust and WGSL), and 0
//! from Δ = 2¹⁸ steps (262 s) on — by then every time constant the scenes allow (≤ 20 s) has
//! decayed below 2⁻¹⁸. Slot 0 is τ = 0 (no memory: 0 for every Δ ≥ 1). The GPU engine uploads
//! the table as a storage buffer (`decay_table` of `shaders/integrate.wgsl`); per-step decays
//! (the NMDA and adaptation currents) are the table's Δ = 1 entries, passed as uniforms.

/// Entries of `lo` (WGSL: `DECAY_LO`), and its mask and bits.
pub const DECAY_LO: u32 = 1024;
pub const DECAY_LO_BITS: u32 = 10;
pub const DECAY_LO_MASK: u32 = DECAY_LO - 1;
/// Entries of `hi`.
pub const DECAY_HI: u32 = 256;
/// Values per slot (WGSL: `DECAY_SLOT_LEN`).
pub const DECAY_SLOT_LEN: u32 = DECAY_LO + DECAY_HI;
/// Steps from which a decay is 0 (WGSL: `DECAY_SPAN`).
pub const DECAY_SPAN: u32 = DECAY_LO * DECAY_HI;
/// The longest time constant a slot may hold, ms (longer ones would not have decayed by
/// [`DECAY_SPAN`]).
pub use crate::limits::MAX_TAU_MS;

/// Time constants (ms per step: steps) and their values, slot by slot.
#[derive(Debug, Clone, PartialEq)]
pub struct DecayTable {
    taus: Vec<f64>,
    values: Vec<f32>,
}

impl Default for DecayTable {
    fn default() -> Self {
        let mut t = DecayTable {
            taus: Vec::new(),
            values: Vec::new(),
        };
        t.slot(0.0);
        t
    }
}

impl DecayTable {
    /// The slot of time constant `tau_steps` (added if new; τ ≤ 0 is slot 0).
    pub fn slot(&mut self, tau_steps: f64) -> u32 {
        let tau = if tau_steps > 0.0 { tau_steps } else { 0.0 };
        if let Some(k) = self.taus.iter().position(|&t| t == tau) {
            return k as u32;
        }
        let e = |steps: f64| -> f32 {
            if tau == 0.0 {
                if steps == 0.0 { 1.0 } else { 0.0 }
            } else {
                (-steps / tau).exp() as f32
            }
        };
        for j in 0..DECAY_LO {
            self.values.push(e(j as f64));
        }
        for m in 0..DECAY_HI {
            self.values.push(e((m * DECAY_LO) as f64));
        }
        self.taus.push(tau);
        (self.taus.len() - 1) as u32
    }

    /// The table as uploaded.
    pub fn values(&self) -> &[f32] {
        &self.values
    }
}

/// e^(−Δ/τ) of table slot `slot`. WGSL twin: `decay` in `shaders/integrate.wgsl`.
#[inline]
pub fn decay(table: &[f32], slot: u32, delta: u32) -> f32 {
    if delta >= DECAY_SPAN {
        return 0.0;
    }
    let base = (slot * DECAY_SLOT_LEN) as usize;
    table[base + (DECAY_LO + (delta >> DECAY_LO_BITS)) as usize]
        * table[base + (delta & DECAY_LO_MASK) as usize]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decay_matches_the_exponential_and_is_zero_past_the_span() {
        let mut t = DecayTable::default();
        let s = t.slot(800.0);
        assert_eq!(t.slot(800.0), s, "a time constant has one slot");
        for delta in [1u32, 7, 1023, 1024, 1025, 5000, 100_000, DECAY_SPAN - 1] {
            let want = (-(delta as f64) / 800.0).exp();
            let got = decay(t.values(), s, delta) as f64;
            assert!(
                (got - want).abs() <= 2.5e-7 * want.max(1e-30) + 1e-37,
                "Δ {delta}: {got} vs {want}"
            );
        }
        assert_eq!(decay(t.values(), s, DECAY_SPAN), 0.0);
        // Slot 0: no memory.
        assert_eq!(decay(t.values(), 0, 1), 0.0);
        assert_eq!(decay(t.values(), 0, 12345), 0.0);
        // The longest allowed time constant is below 2^-18 at the span.
        assert!((-(DECAY_SPAN as f64) / MAX_TAU_MS).exp() < 2f64.powi(-18));
    }
}

//! Neuron models and their parameters.
//!
//! **Izhikevich (2003)**: v' = 0.04v² + 5v + 140 − u + I, u' = a(bv − u); a spike when v ≥ 30 mV,
//! then v ← c, u ← u + d. Integration as in Izhikevich's published code (dt = 1 ms): v in two
//! 0.5 ms half-steps with the same u and I, then u from the *new* v. On the order of reset and
//! update: the published MATLAB code finds `v >= 30` at the top of a step and resets before
//! integrating; culturesim integrates, updates u, then tests and resets at the end of the same
//! step (as the Brian2 and numpy versions of this network used for the speed comparison do). The arithmetic is identical — the
//! u update of the spiking step still sees the overshooting v, as in the published code — and a
//! spike produced by step n (0-based) is stamped (n + 1) ms, its synaptic input reaching the
//! target in the step that starts `delay` ms later.
//!
//! **LIF**: τ dv/dt = −(v − v_rest) + R·I, integrated exactly over 1 ms with constant I
//! (v ← v_rest + (v − v_rest)·k + R·I·(1 − k), k = e^(−1/τ)); a spike at v ≥ v_th, then v ← v_reset
//! and the cell is refractory (v held at v_reset) for `refractory_ms`.
//!
//! Presets (Izhikevich 2003, Fig. 2 / 2004): RS, IB, CH, FS, LTS, TC, RZ. Heterogeneity
//! (Izhikevich 2003's network): excitatory a = 0.02, b = 0.2, c = −65 + 15r², d = 8 − 6r²;
//! inhibitory a = 0.02 + 0.08r, b = 0.25 − 0.05r, c = −65, d = 2; r ~ U(0, 1) per cell.

use crate::scene::NeuronClass;

/// Izhikevich parameters of one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IzhParams {
    pub a: f32,
    pub b: f32,
    pub c: f32,
    pub d: f32,
}

/// The named firing classes.
pub fn preset(class: NeuronClass) -> IzhParams {
    let p = |a, b, c, d| IzhParams { a, b, c, d };
    match class {
        NeuronClass::Rs => p(0.02, 0.2, -65.0, 8.0),
        NeuronClass::Ib => p(0.02, 0.2, -55.0, 4.0),
        NeuronClass::Ch => p(0.02, 0.2, -50.0, 2.0),
        NeuronClass::Fs => p(0.1, 0.2, -65.0, 2.0),
        NeuronClass::Lts => p(0.02, 0.25, -65.0, 2.0),
        NeuronClass::Tc => p(0.02, 0.25, -65.0, 0.05),
        NeuronClass::Rz => p(0.1, 0.26, -65.0, 2.0),
    }
}

/// Izhikevich 2003 heterogeneity for an excitatory (RS) cell.
pub fn heterogeneous_exc(r: f32) -> IzhParams {
    IzhParams {
        a: 0.02,
        b: 0.2,
        c: -65.0 + 15.0 * r * r,
        d: 8.0 - 6.0 * r * r,
    }
}

/// Izhikevich 2003 heterogeneity for an inhibitory (FS) cell.
pub fn heterogeneous_inh(r: f32) -> IzhParams {
    IzhParams {
        a: 0.02 + 0.08 * r,
        b: 0.25 - 0.05 * r,
        c: -65.0,
        d: 2.0,
    }
}

/// Leaky integrate-and-fire parameters (shared by every cell of a run).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LifParams {
    pub v_rest: f32,
    pub v_reset: f32,
    pub v_threshold: f32,
    pub tau_ms: f32,
    /// Input resistance: mV per unit of input current.
    pub resistance: f32,
    pub refractory_ms: u32,
}

impl Default for LifParams {
    fn default() -> Self {
        Self {
            v_rest: -65.0,
            v_reset: -65.0,
            v_threshold: -50.0,
            tau_ms: 20.0,
            resistance: 1.0,
            refractory_ms: 2,
        }
    }
}

impl LifParams {
    /// Per-step decay k = e^(−1 ms/τ).
    pub fn decay(&self) -> f32 {
        (-1.0f64 / self.tau_ms as f64).exp() as f32
    }

    /// Continuous-time firing rate (Hz) under constant input `i`: 1 / (t_ref + τ ln((RI + v_rest
    /// − v_reset) / (RI + v_rest − v_th))), 0 below rheobase.
    pub fn analytic_rate_hz(&self, i: f64) -> f64 {
        let v_inf = self.v_rest as f64 + self.resistance as f64 * i;
        if v_inf <= self.v_threshold as f64 {
            return 0.0;
        }
        let t = self.refractory_ms as f64
            + self.tau_ms as f64
                * ((v_inf - self.v_reset as f64) / (v_inf - self.v_threshold as f64)).ln();
        1000.0 / t
    }
}

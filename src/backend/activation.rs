//! Part 3 of the backend: the activation vector. At each spike on channel n,
//! A ← A·e^(−β·Δt) + 1; between spikes A decays, and the vector read out is V = tanh(δ·A).
//! Times in s, β in s⁻¹ (the paper's 1 s⁻¹), δ dimensionless (0.1).

/// Part 3: the activation vector.
#[derive(Clone)]
pub struct Activation {
    beta_per_s: f64,
    delta: f64,
    a: Vec<f64>,
    last_s: Vec<f64>,
}

impl Activation {
    pub fn new(channels: usize, beta_per_s: f64, delta: f64) -> Self {
        Self {
            beta_per_s,
            delta,
            a: vec![0.0; channels],
            last_s: vec![0.0; channels],
        }
    }

    /// A spike on channel `c` at time `t_s`.
    pub fn spike(&mut self, c: usize, t_s: f64) {
        self.a[c] = self.a[c] * (-self.beta_per_s * (t_s - self.last_s[c])).exp() + 1.0;
        self.last_s[c] = t_s;
    }

    /// V at time `t_s`: tanh(δ·A decayed to t).
    pub fn vector(&self, t_s: f64, out: &mut Vec<f64>) {
        out.clear();
        out.extend(self.a.iter().zip(&self.last_s).map(|(&a, &l)| {
            (self.delta * a * (-self.beta_per_s * (t_s - l).max(0.0)).exp()).tanh()
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn activation_follows_the_formula_on_a_known_train() {
        let mut a = Activation::new(1, 1.0, 0.1);
        a.spike(0, 1.0);
        a.spike(0, 2.0);
        a.spike(0, 2.5);
        // A = ((1·e^-1 + 1)·e^-0.5 + 1) at 2.5 s.
        let want_a = ((1.0f64 * (-1.0f64).exp() + 1.0) * (-0.5f64).exp()) + 1.0;
        let mut v = Vec::new();
        a.vector(2.5, &mut v);
        assert!((v[0] - (0.1 * want_a).tanh()).abs() < 1e-12);
        a.vector(4.5, &mut v);
        assert!((v[0] - (0.1 * want_a * (-2.0f64).exp()).tanh()).abs() < 1e-12);
    }
}

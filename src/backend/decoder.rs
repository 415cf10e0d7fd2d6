//! Part 4 of the backend: the decoder. The Euclidean distance from the activation vector V to
//! each template; the nearest wins when the next is farther by more than the dead band, else no
//! command (a single template wins when V is within the dead band of it). V and the templates
//! are dimensionless, in [0, 1].

use crate::scene::ArmCommand;

/// A decoder template.
#[derive(Debug, Clone, PartialEq)]
pub struct Template {
    pub name: String,
    pub command: ArmCommand,
    pub vector: Vec<f64>,
}

/// Part 4: nearest template with a dead band.
#[derive(Clone)]
pub struct Decoder {
    pub templates: Vec<Template>,
    pub deadband: f64,
}

impl Decoder {
    /// The command for activation vector `v`, if the nearest template beats the next by more
    /// than the dead band; with the distances to every template.
    pub fn decide(&self, v: &[f64]) -> (Option<ArmCommand>, Vec<f64>) {
        let d: Vec<f64> = self
            .templates
            .iter()
            .map(|t| {
                t.vector
                    .iter()
                    .zip(v)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let mut order: Vec<usize> = (0..d.len()).collect();
        order.sort_by(|&a, &b| d[a].total_cmp(&d[b]));
        let cmd = match order.as_slice() {
            [best, next, ..] if d[*next] - d[*best] > self.deadband => {
                Some(self.templates[*best].command)
            }
            [best] if d[*best] < self.deadband => Some(self.templates[*best].command),
            _ => None,
        };
        (cmd, d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dead_band_decides_between_a_move_and_none() {
        let t = |name: &str, v: Vec<f64>| Template {
            name: name.into(),
            command: ArmCommand::from_name(name).unwrap(),
            vector: v,
        };
        let d = Decoder {
            templates: vec![t("left", vec![1.0, 0.0]), t("right", vec![0.0, 1.0])],
            deadband: 0.5,
        };
        assert_eq!(d.decide(&[0.9, 0.1]).0, Some(ArmCommand::Left));
        assert_eq!(d.decide(&[0.5, 0.45]).0, None);
        let three = Decoder {
            templates: vec![
                t("left", vec![1.0, 0.0, 0.0]),
                t("right", vec![0.0, 1.0, 0.0]),
                t("up", vec![0.0, 0.0, 1.0]),
            ],
            deadband: 0.2,
        };
        assert_eq!(three.decide(&[0.0, 0.1, 0.9]).0, Some(ArmCommand::Up));
        assert_eq!(three.decide(&[0.5, 0.5, 0.0]).0, None);
    }
}

//! What `--plots` draws, collected while a session runs from what each dish state produced:
//! the detected spikes (at most [`MAX_SPIKES_KEPT`]), each channel's min/max per 100 ms bin, and
//! the mean activation of the left-half and right-half pads at each decoder instant. Bounded
//! memory: a bin is 60 pairs per 100 ms.

use crate::backend::Decision;
use crate::culture::{ArrayError, ElectrodeArray};
use crate::scene::PadSet;

/// Most detected spikes kept for the raster plot.
pub const MAX_SPIKES_KEPT: usize = 2_000_000;

/// Dish states per envelope bin (100 ms).
const BIN_STEPS: u64 = 100;

/// What the plots need.
#[derive(Debug, Clone, Default)]
pub struct PlotData {
    pub names: Vec<String>,
    /// (t_s, channel) of detected spikes.
    pub spikes: Vec<(f64, usize)>,
    pub spikes_dropped: u64,
    /// Per 100 ms bin: per channel (min, max) of the dish state.
    pub envelope: Vec<Vec<(f64, f64)>>,
    /// At each decoder instant: t_s, mean V of the left-half pads, of the right-half pads.
    pub activation: Vec<(f64, f64, f64)>,
    pub left: Vec<usize>,
    pub right: Vec<usize>,
}

impl PlotData {
    /// Empty, for the electrodes of `array`.
    pub fn new(array: &ElectrodeArray) -> Result<PlotData, ArrayError> {
        let set = |name: &str| array.pads(&PadSet::Named(name.into()), "plots");
        Ok(PlotData {
            names: array.electrodes.iter().map(|e| e.name.clone()).collect(),
            left: set("left")?,
            right: set("right")?,
            ..Default::default()
        })
    }

    /// Dish state `t` (0-based; it ends at `t + 1` ms): its values, the channels that spiked,
    /// and the decision made at it.
    pub fn record(
        &mut self,
        t: u64,
        state: &[f64],
        detected: &[usize],
        decision: Option<&Decision>,
    ) {
        let t_s = (t + 1) as f64 / 1000.0;
        for &c in detected {
            if self.spikes.len() < MAX_SPIKES_KEPT {
                self.spikes.push((t_s, c));
            } else {
                self.spikes_dropped += 1;
            }
        }
        let bin = (t / BIN_STEPS) as usize;
        if self.envelope.len() <= bin {
            self.envelope.push(state.iter().map(|&x| (x, x)).collect());
        } else {
            for (e, &x) in self.envelope[bin].iter_mut().zip(state) {
                *e = (e.0.min(x), e.1.max(x));
            }
        }
        if let Some(d) = decision {
            let mean =
                |idx: &[usize]| idx.iter().map(|&i| d.v[i]).sum::<f64>() / idx.len().max(1) as f64;
            self.activation
                .push((d.t_s, mean(&self.left), mean(&self.right)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelopes_bin_by_100_ms_and_spikes_keep_their_time() {
        let mut p = PlotData::default();
        for t in 0..250u64 {
            let x = t as f64;
            p.record(t, &[x, -x], if t == 7 { &[1] } else { &[] }, None);
        }
        assert_eq!(p.envelope.len(), 3);
        assert_eq!(p.envelope[0], vec![(0.0, 99.0), (-99.0, 0.0)]);
        assert_eq!(p.envelope[2][0], (200.0, 249.0));
        assert_eq!(p.spikes, vec![(0.008, 1)]);
    }
}

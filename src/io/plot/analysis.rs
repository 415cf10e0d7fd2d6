//! The burst figures of `--plots DIR`, each as PNG and SVG: `asdr` (the array-wide spike
//! detection rate in 100 ms bins, electrode-level network bursts shaded, neuron-level burst
//! starts ticked along the top), `raster_bursts` (neuron spikes at their soma's x position, so
//! the rows are the neurons sorted by x; neuron-level bursts shaded; an even sample of at most
//! [`RASTER_NEURONS`](crate::analysis::RASTER_NEURONS) neurons) where a culture ran, and `psth` (each
//! electrode's post-stimulus time histogram, −100 to +300 ms in 10 ms bins, on the array's grid,
//! one line per stimulated pad set) where the stimulus had pulses.

use std::path::{Path, PathBuf};

use image::Rgb;

use super::{Band, LinePlot, PlotError, PositionRaster, PsthGrid, save_both};
use crate::analysis::{Analysis, evoked};

/// Shading of network bursts.
const BURST: Rgb<u8> = Rgb([255, 196, 120]);
/// PSTH span and bin, ms.
const PSTH_FROM_MS: i64 = -100;
const PSTH_TO_MS: i64 = 300;
const PSTH_BIN_MS: i64 = 10;

/// Write the burst figures into `dir` (which exists); `stim` are the stimulation bands of the
/// other figures, `seconds` the record's length. Returns the paths written.
pub fn write(
    dir: &Path,
    a: &Analysis,
    stim: &[Band],
    seconds: f64,
    cells: &[(usize, usize, String)],
    grid: (usize, usize),
) -> Result<Vec<PathBuf>, PlotError> {
    let mut out = Vec::new();
    // Bursts are drawn at least 1/500 of the record wide (2 px), so short ones still show.
    let min_width = seconds / 500.0;
    let burst_bands = |spans: &mut dyn Iterator<Item = (f64, f64)>| -> Vec<Band> {
        let mut b = stim.to_vec();
        b.extend(spans.map(|(s, e)| (s, e.max(s + min_width), BURST, String::new())));
        b
    };

    let mut asdr = LinePlot::new(
        "Array-wide spike detection rate; shaded: electrode network bursts, ticks: neuron-level bursts",
        "time (s)",
        "detected spikes/s, all electrodes",
    );
    asdr.width = 1040;
    asdr.line_width = 1;
    // Drawn as steps, one flat segment per 100 ms bin (a binned rate), 1 px wide: thick joins
    // overshoot at the sharp corners of a dense series.
    let per = 10;
    let pts: Vec<(f64, f64)> = a
        .electrode_bins
        .chunks(per)
        .enumerate()
        .flat_map(|(k, c)| {
            let n: u64 = c.iter().map(|&x| x as u64).sum();
            let (t0, secs) = ((k * per) as f64 * 0.01, c.len() as f64 * 0.01);
            let r = n as f64 / secs;
            [(t0, r), (t0 + secs, r)]
        })
        .collect();
    asdr.add("", pts);
    asdr.bands = burst_bands(&mut a.network.iter().map(|b| {
        (
            (b.start_ms as f64 + 1.0) / 1000.0,
            (b.end_ms as f64 + 1.0) / 1000.0,
        )
    }));
    if let Some(n) = &a.neurons {
        asdr.marks = n
            .bursts
            .iter()
            .map(|b| b.start_ms as f64 / 1000.0)
            .collect();
    }
    out.extend(asdr.save_both(dir, "asdr")?);

    if let Some((n, r)) = a
        .neurons
        .as_ref()
        .and_then(|n| Some((n, n.raster.as_ref()?)))
    {
        let x_max = n.pos.iter().map(|p| p.x as f64).fold(0.0, f64::max);
        let mut title = format!(
            "Neuron spikes by soma x; shaded: neuron-level network bursts ({} of {} neurons, \
             every {} by x",
            r.kept_neurons, r.neurons, r.every
        );
        if r.dropped > 0 {
            title.push_str(&format!("; {} later spikes not drawn", r.dropped));
        }
        title.push(')');
        let bands = burst_bands(
            &mut n
                .bursts
                .iter()
                .map(|b| (b.start_ms as f64 / 1000.0, b.end_ms as f64 / 1000.0)),
        );
        let raster = PositionRaster {
            title,
            spikes: &r.spikes,
            t_max_s: seconds,
            y_range: (0.0, x_max.max(1.0)),
            y_label: "soma x (µm)".into(),
            bands: &bands,
        };
        out.extend(save_both(&raster, dir, "raster_bursts")?);
    }

    if !a.pulses.is_empty() {
        let series: Vec<(String, Vec<Vec<f64>>)> = (0..a.groups.len())
            .map(|g| {
                let onsets = a.onsets(g);
                let per: Vec<Vec<f64>> = a
                    .channel_steps
                    .iter()
                    .map(|t| {
                        evoked::psth(t, &onsets, PSTH_FROM_MS, PSTH_TO_MS, PSTH_BIN_MS, a.steps)
                    })
                    .collect();
                let label = &a.group_labels[g];
                let label = if label.len() > 24 {
                    format!("{} pads", a.groups[g].len())
                } else {
                    format!("pads {label}")
                };
                (format!("{label} ({} pulses)", onsets.len()), per)
            })
            .collect();
        let mut stimulated = vec![false; a.names.len()];
        for &p in a.groups.iter().flatten() {
            stimulated[p] = true;
        }
        let title = match series.as_slice() {
            [(label, _)] => format!("Post-stimulus time histogram per electrode, {label}"),
            _ => "Post-stimulus time histogram per electrode".to_string(),
        };
        let psth = PsthGrid {
            title,
            cells,
            series: &series,
            from_ms: PSTH_FROM_MS as f64,
            bin_ms: PSTH_BIN_MS as f64,
            stimulated: &stimulated,
            cols: grid.0,
            rows: grid.1,
        };
        out.extend(save_both(&psth, dir, "psth")?);
    }
    Ok(out)
}

//! `--plots DIR`: the figures people would rather look at than read — total motion over time in
//! the style of the paper's Figure 3, a spike raster of all channels, the grid of pad traces,
//! and the activation over time — with the stimulation epochs shaded — and the burst figures
//! (`asdr`, `raster_bursts`, `psth`: [`crate::io::plot::analysis`]). Each is written twice,
//! `NAME.png` to look at and `NAME.svg` for papers. Times in seconds.

use std::path::{Path, PathBuf};

use image::Rgb;

use super::{Band, LinePlot, PlotData, PlotError, Raster, TraceGrid, save_both};
use crate::analysis::Analysis;
use crate::backend::BackendSummary;
use crate::stimulus::ScheduledEpoch;

/// Shaded bands for stimulation epochs: left pink, right blue, others (both) grey.
pub fn bands(epochs: &[ScheduledEpoch]) -> Vec<Band> {
    epochs
        .iter()
        .filter(|e| !e.pads.is_empty())
        .map(|e| {
            let colour = match e.label.as_str() {
                "left" => Rgb([255, 228, 228]),
                "right" => Rgb([225, 235, 255]),
                _ => Rgb([235, 235, 235]),
            };
            (
                e.start as f64 / 1000.0,
                e.end as f64 / 1000.0,
                colour,
                format!("stim {}", e.label),
            )
        })
        .collect()
}

/// `tracking.png`/`.svg` of `loop --plots`: the camera's azimuth over time (`camera_az`,
/// `(t_s, degrees)`) against the target's, the stimulation epochs shaded.
pub fn tracking(
    dir: &Path,
    camera_az: &[(f64, f64)],
    target_deg: f64,
    seconds: f64,
    epochs: &[ScheduledEpoch],
) -> Result<Vec<PathBuf>, PlotError> {
    let mut p = LinePlot::new(
        "Closed-loop tracking: where the gripper camera looks, and the target",
        "time (s)",
        "azimuth (deg)",
    );
    let mut az = vec![(0.0, camera_az.first().map_or(0.0, |&(_, a)| a))];
    az.extend(camera_az.iter().copied());
    p.add("camera", az);
    p.add("target", vec![(0.0, target_deg), (seconds, target_deg)]);
    p.bands = bands(epochs);
    p.save_both(dir, "tracking")
}

/// Write the four figures and the burst figures of `analysis` into `dir` (created if needed),
/// each as PNG and SVG; returns their paths.
pub fn write_plots(
    dir: &Path,
    data: &PlotData,
    summary: &BackendSummary,
    analysis: &Analysis,
    epochs: &[ScheduledEpoch],
    seconds: f64,
) -> Result<Vec<PathBuf>, PlotError> {
    std::fs::create_dir_all(dir).map_err(|e| PlotError::Io {
        path: dir.to_path_buf(),
        error: e,
    })?;
    let b = bands(epochs);
    let mut out = Vec::new();

    let mut motion = LinePlot::new(
        "Total motion (Figure 3): −1 per left, +1 per right command",
        "time (s)",
        "total motion",
    );
    let mut pts = vec![(0.0, 0.0)];
    pts.extend(summary.total_motion.iter().copied());
    motion.add("total motion", pts);
    motion.bands = b.clone();
    out.extend(motion.save_both(dir, "total_motion")?);

    let title = if data.spikes_dropped > 0 {
        format!(
            "Detected spikes per channel ({} more not drawn)",
            data.spikes_dropped
        )
    } else {
        "Detected spikes per channel".to_string()
    };
    let raster = Raster {
        title,
        names: &data.names,
        spikes: &data.spikes,
        t_max_s: seconds,
        bands: &b,
    };
    out.extend(save_both(&raster, dir, "raster")?);

    let (cells, cols, rows) = pad_cells(&data.names);
    let grid = TraceGrid {
        title: "Pad voltages (min/max per 100 ms), each panel scaled to its own range".into(),
        cells: &cells,
        envelope: &data.envelope,
        cols,
        rows,
    };
    out.extend(save_both(&grid, dir, "pad_traces")?);

    let mut act = LinePlot::new(
        "Activation V = tanh(ΔA), mean over the left-half and right-half pads",
        "time (s)",
        "V",
    );
    act.add(
        "left pads",
        data.activation.iter().map(|&(t, l, _)| (t, l)).collect(),
    );
    act.add(
        "right pads",
        data.activation.iter().map(|&(t, _, r)| (t, r)).collect(),
    );
    act.bands = b.clone();
    out.extend(act.save_both(dir, "activation")?);
    out.extend(crate::io::plot::analysis::write(
        dir,
        analysis,
        &b,
        seconds,
        &cells,
        (cols, rows),
    )?);
    Ok(out)
}

/// Where each pad's panel goes: MCS names are column-then-row digits (the 8×8 array as seen
/// from above); other layouts fill a square grid in order. Returns the cells, columns and rows.
fn pad_cells(names: &[String]) -> (Vec<(usize, usize, String)>, usize, usize) {
    let mcs = names
        .iter()
        .all(|n| n.len() == 2 && n.bytes().all(|c| (b'1'..=b'8').contains(&c)));
    let side = (names.len() as f64).sqrt().ceil().max(1.0) as usize;
    let cells = names
        .iter()
        .enumerate()
        .map(|(i, n)| match n.as_bytes() {
            &[c, r] if mcs => ((c - b'1') as usize, (r - b'1') as usize, n.clone()),
            _ => (i % side, i / side, n.clone()),
        })
        .collect();
    let (cols, rows) = if mcs { (8, 8) } else { (side, side) };
    (cells, cols, rows)
}

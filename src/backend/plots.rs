//! `--plots DIR`: the PNGs people would rather look at than read — total motion over time in
//! the style of the paper's Figure 3, a spike raster of all channels, the grid of pad traces,
//! and the activation over time — with the stimulation epochs shaded.

use std::path::{Path, PathBuf};

use image::Rgb;

use super::BackendSummary;
use crate::io::plot::{LinePlot, raster_png, trace_grid_png};
use crate::session::PlotData;
use crate::stimulus::ScheduledEpoch;

/// Shaded bands for stimulation epochs: left pink, right blue, others (both) grey.
pub fn bands(epochs: &[ScheduledEpoch]) -> Vec<(f64, f64, Rgb<u8>, String)> {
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

/// Write the four plots into `dir` (created if needed); returns their paths.
pub fn write_plots(
    dir: &Path,
    data: &PlotData,
    summary: &BackendSummary,
    epochs: &[ScheduledEpoch],
    seconds: f64,
) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let b = bands(epochs);
    let mut out = Vec::new();
    let save = |img: image::RgbImage, name: &str, out: &mut Vec<PathBuf>| -> Result<(), String> {
        let p = dir.join(name);
        img.save(&p)
            .map_err(|e| format!("cannot write {}: {e}", p.display()))?;
        out.push(p);
        Ok(())
    };

    let mut motion = LinePlot::new(
        "Total motion (Figure 3): -1 per left, +1 per right command",
        "time (s)",
        "total motion",
    );
    let mut pts = vec![(0.0, 0.0)];
    pts.extend(summary.total_motion.iter().copied());
    motion.add("total motion", pts);
    motion.bands = b.clone();
    save(motion.render(), "total_motion.png", &mut out)?;

    let title = if data.spikes_dropped > 0 {
        format!(
            "Detected spikes per channel ({} more not drawn)",
            data.spikes_dropped
        )
    } else {
        "Detected spikes per channel".to_string()
    };
    save(
        raster_png(&title, &data.names, &data.spikes, seconds, &b),
        "raster.png",
        &mut out,
    )?;

    // MCS names are column-then-row digits; other layouts fill a square grid in order.
    let mcs = data
        .names
        .iter()
        .all(|n| n.len() == 2 && n.bytes().all(|c| (b'1'..=b'8').contains(&c)));
    let side = (data.names.len() as f64).sqrt().ceil().max(1.0) as usize;
    let cells: Vec<(usize, usize, String)> = data
        .names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            if mcs {
                let b = n.as_bytes();
                ((b[0] - b'1') as usize, (b[1] - b'1') as usize, n.clone())
            } else {
                (i % side, i / side, n.clone())
            }
        })
        .collect();
    let (cols, rows) = if mcs { (8, 8) } else { (side, side) };
    save(
        trace_grid_png(
            "Pad voltages (min/max per 100 ms), each panel scaled to its own range",
            &cells,
            &data.envelope,
            cols,
            rows,
        ),
        "pad_traces.png",
        &mut out,
    )?;

    let mut act = LinePlot::new(
        "Activation V = tanh(delta A), mean over the left-half and right-half pads",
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
    act.bands = b;
    save(act.render(), "activation.png", &mut out)?;
    Ok(out)
}

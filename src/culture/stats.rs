//! Statistics of a culture, as `culturesim info` prints them (text or `--json`). Lengths are
//! straight soma–soma distances in µm.

use serde::Serialize;

use super::{CellKind, Culture};

/// Width of the connection-length histogram bins, µm.
pub const LENGTH_BIN_UM: f64 = 25.0;

/// What `info` reports. JSON key names are a contract (see the README).
#[derive(Debug, Clone, Serialize)]
pub struct CultureStats {
    pub seed: u64,
    pub dish_um: f64,
    pub site_um: f64,
    pub cells_plated: u64,
    pub cells_alive: usize,
    pub excitatory: usize,
    pub inhibitory: usize,
    /// Surviving cells per mm² of dish.
    pub alive_per_mm2: f64,
    pub synapses: usize,
    pub excitatory_synapses: usize,
    pub inhibitory_synapses: usize,
    pub mean_out_degree: f64,
    pub out_degree_sd: f64,
    pub max_out_degree: usize,
    pub max_in_degree: usize,
    pub mean_connection_length_um: f64,
    /// Centre of the fullest histogram bin.
    pub connection_length_mode_um: f64,
    /// Counts of connection lengths in bins of `LENGTH_BIN_UM` from 0.
    pub connection_length_histogram: Vec<u64>,
    pub connection_length_bin_um: f64,
    pub mean_delay_ms: f64,
    pub max_delay_ms: u16,
    pub electrodes: usize,
    pub reference_electrode: Option<String>,
    pub electrode_radius_um: f64,
    /// Mean number of cells within the sensing radius of a pad.
    pub mean_cells_per_electrode: f64,
}

/// Compute the statistics of `c`.
pub fn stats(c: &Culture) -> CultureStats {
    let n = c.cells.len();
    let s = &c.synapses;
    let m = s.synapses();
    let excitatory = c.cells.excitatory();
    let mut degrees_sq = 0.0f64;
    let mut max_out = 0usize;
    let mut in_degree = vec![0u32; n];
    let mut length_sum = 0.0f64;
    let mut hist: Vec<u64> = Vec::new();
    let mut exc_syn = 0usize;
    for i in 0..n {
        let row = s.row(i);
        let d = row.len();
        degrees_sq += (d * d) as f64;
        max_out = max_out.max(d);
        if c.cells.kind[i] == CellKind::Excitatory {
            exc_syn += d;
        }
        // In f64, so the sum over tens of thousands of synapses keeps its digits.
        let pi = c.cells.pos_um[i].as_dvec2();
        for k in row {
            let j = s.target[k] as usize;
            in_degree[j] += 1;
            let len = (c.cells.pos_um[j].as_dvec2() - pi).length();
            length_sum += len;
            let bin = (len / LENGTH_BIN_UM) as usize;
            if bin >= hist.len() {
                hist.resize(bin + 1, 0);
            }
            hist[bin] += 1;
        }
    }
    let mean_out = if n > 0 { m as f64 / n as f64 } else { 0.0 };
    let var = if n > 0 {
        degrees_sq / n as f64 - mean_out * mean_out
    } else {
        0.0
    };
    let mode_bin = hist
        .iter()
        .enumerate()
        .max_by_key(|&(i, &v)| (v, std::cmp::Reverse(i)))
        .map(|(i, _)| i);
    let radius = c.array.radius_um as f64;
    let near: usize = c
        .array
        .electrodes
        .iter()
        .map(|e| {
            (0..n)
                .filter(|&i| {
                    (c.cells.pos_um[i].as_dvec2() - e.pos_um.as_dvec2()).length_squared()
                        <= radius * radius
                })
                .count()
        })
        .sum();
    let ne = c.array.electrodes.len();
    CultureStats {
        seed: c.seed,
        dish_um: c.dish_um as f64,
        site_um: c.site_um as f64,
        cells_plated: c.cells_plated,
        cells_alive: n,
        excitatory,
        inhibitory: n - excitatory,
        alive_per_mm2: n as f64 / (c.dish_um as f64 / 1000.0).powi(2),
        synapses: m,
        excitatory_synapses: exc_syn,
        inhibitory_synapses: m - exc_syn,
        mean_out_degree: mean_out,
        out_degree_sd: var.max(0.0).sqrt(),
        max_out_degree: max_out,
        max_in_degree: in_degree.iter().copied().max().unwrap_or(0) as usize,
        mean_connection_length_um: if m > 0 { length_sum / m as f64 } else { 0.0 },
        connection_length_mode_um: mode_bin
            .map(|b| (b as f64 + 0.5) * LENGTH_BIN_UM)
            .unwrap_or(0.0),
        connection_length_histogram: hist,
        connection_length_bin_um: LENGTH_BIN_UM,
        mean_delay_ms: if m > 0 {
            s.delay_ms.iter().map(|&d| d as f64).sum::<f64>() / m as f64
        } else {
            0.0
        },
        max_delay_ms: s.max_delay_ms(),
        electrodes: ne,
        reference_electrode: c
            .array
            .reference
            .map(|r| c.array.electrodes[r].name.clone()),
        electrode_radius_um: radius,
        mean_cells_per_electrode: if ne > 0 { near as f64 / ne as f64 } else { 0.0 },
    }
}

impl CultureStats {
    /// Human-readable report.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let mut line = |k: &str, v: String| out.push_str(&format!("{k:<28}{v}\n"));
        line("seed", self.seed.to_string());
        line(
            "dish",
            format!("{} µm square, {} µm sites", self.dish_um, self.site_um),
        );
        line("cells plated", self.cells_plated.to_string());
        line(
            "cells alive",
            format!("{} ({:.1} per mm²)", self.cells_alive, self.alive_per_mm2),
        );
        line(
            "excitatory / inhibitory",
            format!("{} / {}", self.excitatory, self.inhibitory),
        );
        line(
            "synapses",
            format!(
                "{} ({} excitatory, {} inhibitory)",
                self.synapses, self.excitatory_synapses, self.inhibitory_synapses
            ),
        );
        line(
            "out-degree",
            format!(
                "mean {:.2}, sd {:.2}, max {}",
                self.mean_out_degree, self.out_degree_sd, self.max_out_degree
            ),
        );
        line("max in-degree", self.max_in_degree.to_string());
        line(
            "connection length",
            format!(
                "mean {:.1} µm, mode {:.1} µm",
                self.mean_connection_length_um, self.connection_length_mode_um
            ),
        );
        line(
            "axonal delay",
            format!(
                "mean {:.2} ms, max {} ms",
                self.mean_delay_ms, self.max_delay_ms
            ),
        );
        line(
            "electrodes",
            format!(
                "{} (reference {}), radius {} µm, {:.1} cells per pad",
                self.electrodes,
                self.reference_electrode.as_deref().unwrap_or("none"),
                self.electrode_radius_um,
                self.mean_cells_per_electrode
            ),
        );
        out
    }
}

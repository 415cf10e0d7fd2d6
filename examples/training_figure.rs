//! The training experiments' figures, from the run summaries `scripts/training_experiments.sh`
//! writes (`DIR/sm_*_SEED.json`, `jimbo_*_SEED.json`, `fig3_*_SEED.json`), drawn with the
//! crate's own [`LinePlot`] (PNG, DejaVu Sans embedded):
//!
//! - `training_learning_curves.png`: stimuli to criterion per cycle, the mean over seeds, for
//!   the contingent protocol with STDP, its yoked control and the protocol with STDP off;
//! - `training_tetanus.png`: the pathways' mean change after the tetanus by their prior
//!   correlation with the tetanized pathway (pooled over seeds, in quintiles), for the
//!   tetanus, no tetanus and STDP off;
//! - `training_figure3.png`: the paper's Figure 3 total motion, the mean over seeds, with STDP
//!   off and on.
//!
//! Usage: `cargo run --release --example training_figure -- DIR OUT_DIR`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use culturesim::io::plot::LinePlot;
use image::Rgb;
use serde_json::Value;

/// Every `DIR/STEM_SEED.json`, by seed.
fn summaries(dir: &Path, stem: &str) -> BTreeMap<u64, Value> {
    let mut out = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let Some(seed) = name
            .strip_prefix(&format!("{stem}_"))
            .and_then(|t| t.strip_suffix(".json"))
            .and_then(|t| t.parse::<u64>().ok())
        else {
            continue;
        };
        if let Some(v) = std::fs::read_to_string(e.path())
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
        {
            out.insert(seed, v);
        }
    }
    out
}

/// Stimuli to criterion per cycle (a cycle that never met it: its stimuli).
fn curve(v: &Value) -> Vec<f64> {
    v["training"]["cycles"]
        .as_array()
        .map(|cs| {
            cs.iter()
                .map(|c| {
                    c["stimuli_to_criterion"]
                        .as_f64()
                        .or(c["stimuli"].as_f64())
                        .unwrap_or(f64::NAN)
                })
                .collect()
        })
        .unwrap_or_default()
}

fn mean_by_index(curves: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let n = curves.iter().map(Vec::len).max().unwrap_or(0);
    (0..n)
        .filter_map(|i| {
            let xs: Vec<f64> = curves.iter().filter_map(|c| c.get(i).copied()).collect();
            (!xs.is_empty()).then(|| ((i + 1) as f64, xs.iter().sum::<f64>() / xs.len() as f64))
        })
        .collect()
}

fn learning_curves(dir: &Path, out: &Path) -> Result<(), String> {
    let mut p = LinePlot::new("Stimuli to criterion", "cycle", "stimuli to criterion");
    for (label, stem) in [
        ("contingent, STDP on", "sm_contingent"),
        ("yoked, STDP on", "sm_yoked"),
        ("contingent, STDP off", "sm_nostdp"),
    ] {
        let runs = summaries(dir, stem);
        let curves: Vec<Vec<f64>> = runs.values().map(curve).collect();
        p.add(
            &format!("{label} ({} seeds)", runs.len()),
            mean_by_index(&curves),
        );
    }
    p.save(&out.join("training_learning_curves.png"))
        .map_err(|e| e.to_string())
}

fn tetanus(dir: &Path, out: &Path) -> Result<(), String> {
    let mut p = LinePlot::new(
        "Change after the tetanus",
        "prior correlation with the tetanized pathway (quintile mean)",
        "relative change of the pathway's response",
    );
    for (label, stem) in [
        ("tetanus, STDP on", "jimbo_tetanus"),
        ("no tetanus, STDP on", "jimbo_none"),
        ("tetanus, STDP off", "jimbo_nostdp"),
    ] {
        let mut pts: Vec<(f64, f64)> = Vec::new();
        for v in summaries(dir, stem).values() {
            for q in v["training"]["tetanus"]["pathways"]
                .as_array()
                .into_iter()
                .flatten()
            {
                if let (Some(x), Some(y)) = (q["prior_correlation"].as_f64(), q["change"].as_f64())
                {
                    pts.push((x, y));
                }
            }
        }
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let bins = 5.min(pts.len());
        let quint: Vec<(f64, f64)> = (0..bins)
            .map(|b| {
                let part = &pts[b * pts.len() / bins..(b + 1) * pts.len() / bins];
                let n = part.len().max(1) as f64;
                (
                    part.iter().map(|p| p.0).sum::<f64>() / n,
                    part.iter().map(|p| p.1).sum::<f64>() / n,
                )
            })
            .collect();
        p.add(label, quint);
    }
    p.save(&out.join("training_tetanus.png"))
        .map_err(|e| e.to_string())
}

fn figure3(dir: &Path, out: &Path) -> Result<(), String> {
    let mut p = LinePlot::new("Figure 3, mean", "time (s)", "total motion");
    p.bands = vec![
        (5.0, 25.0, Rgb([255, 228, 228]), "stim left".into()),
        (35.0, 55.0, Rgb([225, 235, 255]), "stim right".into()),
    ];
    for (label, stem) in [("STDP off", "fig3_static"), ("STDP on", "fig3_stdp")] {
        let runs = summaries(dir, stem);
        let mut sum: BTreeMap<i64, (f64, f64)> = BTreeMap::new();
        for v in runs.values() {
            for pt in v["total_motion"].as_array().into_iter().flatten() {
                if let (Some(t), Some(m)) = (pt[0].as_f64(), pt[1].as_f64()) {
                    let e = sum.entry((t * 1000.0).round() as i64).or_default();
                    e.0 += m;
                    e.1 += 1.0;
                }
            }
        }
        let pts = sum
            .into_iter()
            .map(|(t, (s, n))| (t as f64 / 1000.0, s / n))
            .collect();
        p.add(&format!("{label} ({} seeds)", runs.len()), pts);
    }
    p.save(&out.join("training_figure3.png"))
        .map_err(|e| e.to_string())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dir, out] = args.as_slice() else {
        eprintln!("usage: training_figure DIR OUT_DIR");
        std::process::exit(2);
    };
    let (dir, out) = (PathBuf::from(dir), PathBuf::from(out));
    let mut failed = false;
    for (name, f) in [
        (
            "learning curves",
            learning_curves as fn(&Path, &Path) -> Result<(), String>,
        ),
        ("tetanus", tetanus),
        ("figure 3", figure3),
    ] {
        if let Err(e) = f(&dir, &out) {
            eprintln!("training_figure: {name}: {e}");
            failed = true;
        }
    }
    std::process::exit(failed as i32);
}

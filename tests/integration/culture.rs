//! Plating and growth against what the model promises: counts within binomial bounds, the
//! excitatory fraction, the out-degree, the connection-length distribution, image maps, the
//! random-walk model's neighbour bias, and independence from the number of threads.

use culturesim::culture::{CellKind, Culture};
use culturesim::scene::Scene;

use crate::common::*;

/// |x − mean| within `k` standard deviations.
fn within_sd(x: f64, mean: f64, var: f64, k: f64) -> bool {
    (x - mean).abs() <= k * var.sqrt().max(1.0)
}

#[test]
fn cell_counts_match_density_area_and_survival() {
    for seed in 1..=4u64 {
        for (density, survival) in [(1000.0, 0.475), (400.0, 0.55), (800.0, 0.4)] {
            let scene = scene_with(&[
                &format!("plating.density_per_mm2={density}"),
                &format!("plating.survival={survival}"),
                &format!("run.seed={seed}"),
            ]);
            let c = build(scene).culture;
            // Occupancy is scaled so that the expected number plated is density × area; its
            // variance (a sum of Bernoullis) is at most the mean.
            let target = density * 6.25;
            let plated = c.cells_plated as f64;
            assert!(
                within_sd(plated, target, target, 5.0),
                "seed {seed}: plated {plated}, expected {target}"
            );
            let alive = c.cells.len() as f64;
            assert!(
                within_sd(
                    alive,
                    plated * survival,
                    plated * survival * (1.0 - survival),
                    5.0
                ),
                "seed {seed}: alive {alive} of {plated} at survival {survival}"
            );
            let exc = c.cells.excitatory() as f64;
            assert!(
                within_sd(exc, alive * 0.8, alive * 0.16, 5.0),
                "seed {seed}: {exc} excitatory of {alive}"
            );
        }
    }
}

#[test]
fn excitatory_fraction_follows_the_key() {
    for f in [0.0, 0.5, 1.0] {
        let c = build(scene_with(&[&format!("neurons.excitatory_fraction={f}")])).culture;
        let n = c.cells.len() as f64;
        let exc = c.cells.excitatory() as f64;
        assert!(
            within_sd(exc, n * f, n * f * (1.0 - f), 5.0),
            "{f}: {exc}/{n}"
        );
    }
}

#[test]
fn cells_sit_inside_their_sites_on_the_dish() {
    let c = build(scene_with(&[])).culture;
    let offset = (2500.0 - 83.0 * 30.0) / 2.0;
    for i in 0..c.cells.len() {
        let (x, y) = (c.cells.pos_um[i].x, c.cells.pos_um[i].y);
        assert!(x >= offset && x < 2500.0 - offset && y >= offset && y < 2500.0 - offset);
    }
    // At most one cell per site.
    let mut sites: Vec<(i32, i32)> = (0..c.cells.len())
        .map(|i| {
            (
                ((c.cells.pos_um[i].x - offset) / 30.0) as i32,
                ((c.cells.pos_um[i].y - offset) / 30.0) as i32,
            )
        })
        .collect();
    let n = sites.len();
    sites.sort();
    sites.dedup();
    assert_eq!(sites.len(), n);
}

fn lengths(c: &Culture) -> Vec<f64> {
    let s = &c.synapses;
    let mut out = Vec::with_capacity(s.synapses());
    for i in 0..c.cells.len() {
        for k in s.row(i) {
            let j = s.target[k] as usize;
            let dx = (c.cells.pos_um[j].x - c.cells.pos_um[i].x) as f64;
            let dy = (c.cells.pos_um[j].y - c.cells.pos_um[i].y) as f64;
            out.push((dx * dx + dy * dy).sqrt());
        }
    }
    out
}

#[test]
fn dense_culture_has_mean_out_degree_near_22() {
    for seed in [1u64, 2, 3] {
        let c = build(scene_with(&[&format!("run.seed={seed}")])).culture;
        let mean = c.synapses.synapses() as f64 / c.cells.len() as f64;
        // Poisson(22) over ~3000 neurons: standard error 0.09.
        assert!(
            (mean - 22.0).abs() < 0.5,
            "seed {seed}: mean out-degree {mean}"
        );
        // Rows: no self-connections, no duplicates, sorted targets, Dale's law, delays ≥ 1.
        let s = &c.synapses;
        for i in 0..c.cells.len() {
            let row = &s.target[s.row(i)];
            assert!(
                row.windows(2).all(|w| w[0] < w[1]),
                "row {i} unsorted or duplicate"
            );
            assert!(!row.contains(&(i as u32)), "self-connection at {i}");
            for k in s.row(i) {
                let w = s.weight[k];
                let syn = &Scene::default().synapses;
                match c.cells.kind[i] {
                    CellKind::Excitatory => assert_eq!(w as f64, syn.weight_exc),
                    CellKind::Inhibitory => assert_eq!(w as f64, -syn.weight_inh),
                }
                assert!(s.delay_ms[k] >= 1);
            }
        }
    }
}

#[test]
fn sparse_culture_has_lower_out_degree_as_the_gaussian_predicts() {
    // At 30 cells/mm² plated (~14 alive per mm²) a neuron has only a few candidates with a
    // non-negligible probability, so it runs out of candidates long before its Poisson(22)
    // out-degree. The expected out-degree is then E[min(K, A)] with A the number of accepted
    // candidates; with A ≪ K this is ≈ Σ_j P(d_ij), computed here by brute force.
    let c = build(scene_with(&["plating.density_per_mm2=30"])).culture;
    let n = c.cells.len();
    let mean = c.synapses.synapses() as f64 / n as f64;
    let p = |d: f64| 0.5 * (-(d - 200.0).powi(2) / (2.0 * 100.0f64.powi(2))).exp();
    let mut expected = 0.0;
    for i in 0..n {
        for j in 0..n {
            if i != j {
                let dx = (c.cells.pos_um[j].x - c.cells.pos_um[i].x) as f64;
                let dy = (c.cells.pos_um[j].y - c.cells.pos_um[i].y) as f64;
                let d = (dx * dx + dy * dy).sqrt();
                if d <= 600.0 {
                    expected += p(d);
                }
            }
        }
    }
    expected /= n as f64;
    assert!(mean < 5.0, "sparse mean out-degree {mean}");
    assert!(
        (mean - expected).abs() < 0.15 * expected,
        "mean out-degree {mean}, brute-force expectation {expected}"
    );
}

#[test]
fn connection_lengths_peak_between_100_and_300_um() {
    for seed in [1u64, 7] {
        let c = build(scene_with(&[&format!("run.seed={seed}")])).culture;
        let mut hist = [0usize; 32];
        for d in lengths(&c) {
            hist[((d / 25.0) as usize).min(31)] += 1;
        }
        let mode = hist
            .iter()
            .enumerate()
            .max_by_key(|&(_, &v)| v)
            .map(|(i, _)| i as f64 * 25.0 + 12.5)
            .unwrap();
        assert!(
            (100.0..=300.0).contains(&mode),
            "seed {seed}: mode {mode} µm, {hist:?}"
        );
        // Nothing beyond the cutoff (peak + 4 SD).
        assert!(lengths(&c).iter().all(|&d| d <= 600.0 + 1e-3));
    }
}

#[test]
fn black_half_of_an_image_plates_no_cells() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("half.png");
    let img = image::RgbImage::from_fn(200, 200, |x, _| {
        if x < 100 {
            image::Rgb([0, 0, 0])
        } else {
            image::Rgb([255, 40, 40])
        }
    });
    img.save(&png).unwrap();
    let image = format!("plating.image=\"{}\"", path_str(&png));
    let mut scene = scene_with(&[
        "plating.adhesion=image",
        "plating.density_per_mm2=400",
        &image,
    ]);
    let c = build(scene.clone()).culture;
    assert!(c.cells.len() > 500);
    // Only the border site column can catch the resampling filter's blur.
    let left = (0..c.cells.len())
        .filter(|&i| c.cells.pos_um[i].x < 1250.0 - 30.0)
        .count();
    assert_eq!(left, 0, "cells in the black half");
    // The right half holds 41 or 42 columns of 83 sites: 400 cells/mm² is within it, 800 is not.
    scene.plating.density_per_mm2 = 800.0;
    let e = culturesim::culture::build(&culturesim::scene::LoadedScene::from_scene(scene))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("plating.density_per_mm2") && e.contains("maximum"),
        "{e}"
    );
}

#[test]
fn random_walk_connects_mostly_to_neighbours() {
    let c = build(scene_with(&["growth.model=random_walk"])).culture;
    let n = c.cells.len();
    let m = c.synapses.synapses();
    assert!(m as f64 / n as f64 > 5.0, "too few connections: {m}");
    assert!(
        m as f64 / n as f64 <= 22.5,
        "out-degree above the Poisson cap"
    );
    // Connection probability per distance shell: connections in the shell over pairs in it.
    let shells = [(0.0, 60.0), (100.0, 160.0), (250.0, 310.0), (400.0, 460.0)];
    let mut pairs = [0f64; 4];
    for i in 0..n {
        for j in 0..n {
            if i == j {
                continue;
            }
            let dx = (c.cells.pos_um[j].x - c.cells.pos_um[i].x) as f64;
            let dy = (c.cells.pos_um[j].y - c.cells.pos_um[i].y) as f64;
            let d = (dx * dx + dy * dy).sqrt();
            for (k, &(lo, hi)) in shells.iter().enumerate() {
                if d >= lo && d < hi {
                    pairs[k] += 1.0;
                }
            }
        }
    }
    let mut conns = [0f64; 4];
    for d in lengths(&c) {
        for (k, &(lo, hi)) in shells.iter().enumerate() {
            if d >= lo && d < hi {
                conns[k] += 1.0;
            }
        }
    }
    let p: Vec<f64> = (0..4).map(|k| conns[k] / pairs[k]).collect();
    assert!(
        p[0] > 2.0 * p[1] && p[1] > 2.0 * p[2] && p[2] > p[3],
        "connection probability by shell should fall with distance: {p:?}"
    );
    // Shorter wiring than the Gaussian model's 200 µm peak.
    let gauss = build(scene_with(&[])).culture;
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(lengths(&c)) < 0.75 * mean(lengths(&gauss)));
}

#[test]
fn first_contact_walks_also_wire_the_culture() {
    let c = build(scene_with(&[
        "growth.model=random_walk",
        "growth.walk_stop=first_contact",
    ]))
    .culture;
    let degree = c.synapses.synapses() as f64 / c.cells.len() as f64;
    assert!(degree > 5.0 && degree <= 22.5, "{degree}");
}

#[test]
fn result_does_not_depend_on_thread_count() {
    for model in ["gaussian", "random_walk"] {
        let scene = scene_with(&[
            &format!("growth.model={model}"),
            "synapses.weight_jitter=0.3",
        ]);
        let pool = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
        };
        let one = pool(1).install(|| build(scene.clone()).culture);
        let two = pool(2).install(|| build(scene.clone()).culture);
        let three = pool(3).install(|| build(scene.clone()).culture);
        assert!(
            one == two && two == three,
            "{model}: cultures differ across thread counts"
        );
    }
}

#[test]
fn weight_jitter_spreads_weights_within_bounds() {
    let c = build(scene_with(&["synapses.weight_jitter=0.5"])).culture;
    let s = &c.synapses;
    let mut distinct = std::collections::BTreeSet::new();
    for i in 0..c.cells.len() {
        for k in s.row(i) {
            let w = s.weight[k].abs();
            let syn = &Scene::default().synapses;
            let mag = if c.cells.kind[i] == CellKind::Excitatory {
                syn.weight_exc as f32
            } else {
                syn.weight_inh as f32
            };
            assert!(w >= 0.5 * mag - 1e-4 && w <= 1.5 * mag + 1e-4, "{w}");
            distinct.insert(w.to_bits());
        }
    }
    assert!(distinct.len() > 1000);
}

#[test]
fn delays_follow_length_over_velocity() {
    let c = build(scene_with(&["synapses.conduction_velocity_um_per_ms=100"])).culture;
    let s = &c.synapses;
    let ls = lengths(&c);
    for (k, d) in ls.iter().enumerate() {
        let want = (d / 100.0).round().max(1.0) as u16;
        // Lengths are recomputed here in f64 from f32 positions: skip exact ties.
        if ((d / 100.0).fract() - 0.5).abs() > 1e-3 {
            assert_eq!(s.delay_ms[k], want, "synapse {k}: {d} µm");
        }
    }
    assert!(s.max_delay_ms() >= 5);
}

/// Ctrl-C while a million-cell culture grows (about 5 s here) ends `build` within moments,
/// with the reason and no culture file.
#[test]
fn ctrl_c_stops_a_long_growth_and_writes_nothing() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("big.culture");
    let child = Command::new(env!("CARGO_BIN_EXE_culturesim"))
        .args([
            "build",
            "scenes/paper_uniform.toml",
            "--output",
            path_str(&out),
            "--set",
            "dish.size_um=45900",
        ])
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start culturesim");
    // Past loading and plating (a quarter of a second), inside the growth.
    std::thread::sleep(Duration::from_millis(1200));
    let sent = Instant::now();
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(killed.success());
    let o = child.wait_with_output().expect("wait");
    let waited = sent.elapsed();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    // Growth of the whole culture takes minutes; stopping takes moments. The bound is about
    // a growth that ignores the signal, generous on a shared machine.
    assert!(
        waited < Duration::from_secs(30),
        "took {waited:?} after the signal"
    );
    assert!(!out.exists());
}

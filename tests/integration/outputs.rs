//! The per-neuron outputs: the spike file of `run --spikes` and `loop --spikes` (`t_ms,neuron`,
//! every spike the engine produced, the same rows as stepping the engine directly, complete on
//! Ctrl-C, an error rather than an incomplete file when the raster drops spikes) and the cell
//! table of `info --cells` (one row per neuron, types and positions of the culture); bad paths
//! are bad input (exit 2). The GPU engine's spike file is the CPU engine's, byte for byte.

use std::path::Path;

use culturesim::culture::CellKind;
use culturesim::engine::cpu::CpuEngine;
use culturesim::engine::{BatchOutput, Engine, Network};
use culturesim::scene::LoadedScene;
use culturesim::stimulus::Stimulus;

use crate::common::*;

/// The paper's uniform culture: these tests pin its neuron and spike counts.
const SCENE: &str = "scenes/paper_uniform.toml";

/// A spike file's rows `(t_ms, neuron)`, after checking its header and that every row is two
/// whole numbers.
fn spike_rows(path: &Path) -> Vec<(u64, u32)> {
    let text = std::fs::read_to_string(path).expect("the spike file");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t_ms,neuron"), "{text:.200}");
    lines
        .enumerate()
        .map(|(k, line)| {
            let (t, i) = line
                .split_once(',')
                .unwrap_or_else(|| panic!("row {k}: {line}"));
            (t.parse().expect("t_ms"), i.parse().expect("neuron"))
        })
        .collect()
}

/// The rows are in time, then neuron, order, at 1 ms or later, no later than the run's last
/// step, of neurons the culture has; and there is one per spike the summary counts.
fn assert_consistent(rows: &[(u64, u32)], summary: &serde_json::Value) {
    let steps = summary["steps"].as_u64().unwrap();
    let neurons = summary["neurons"].as_u64().unwrap();
    assert_eq!(rows.len() as u64, summary["spikes_total"].as_u64().unwrap());
    assert!(!rows.is_empty(), "no spikes at all");
    assert!(rows.windows(2).all(|w| w[0] < w[1]), "not sorted");
    assert!(rows.iter().all(|&(t, _)| (1..=steps).contains(&t)));
    assert!(rows.iter().all(|&(_, i)| (i as u64) < neurons));
}

#[test]
fn the_spike_file_has_every_spike_of_the_run_as_the_engine_produced_it() {
    let dir = tempfile::tempdir().unwrap();
    let spikes = dir.path().join("spikes.csv");
    let summary = json_of(&culturesim(&[
        "run",
        SCENE,
        "--engine",
        "cpu",
        "--duration",
        "6",
        "--spikes",
        path_str(&spikes),
    ]));
    let rows = spike_rows(&spikes);
    assert_consistent(&rows, &summary);
    assert_eq!(summary["steps"], 6000);
    assert_eq!(summary["raster_dropped"], 0);

    // The same scene stepped on the engine directly: the same spikes, stamped n + 1.
    let loaded = LoadedScene::from_scene(scene_with(&[]));
    let culture = build(loaded.scene.clone()).culture;
    let net = Network::from_culture(&culture, &loaded.scene).expect("network");
    let stimulus = Stimulus::from_scene(&loaded, &culture.array).expect("stimulus");
    let mut engine = CpuEngine::new(net, 1 << 20);
    let (mut amps, mut out) = (Vec::new(), BatchOutput::default());
    let mut direct = Vec::new();
    while engine.step() < 6000 {
        stimulus.fill(engine.step(), 100, &mut amps);
        engine.step_batch(&amps, 100, &mut out).expect("batch");
        assert_eq!(out.raster_dropped, 0);
        direct.extend(
            out.spikes
                .iter()
                .map(|&(s, i)| (out.first_step + s as u64 + 1, i)),
        );
    }
    assert_eq!(rows.len(), direct.len());
    if let Some(k) = (0..rows.len()).find(|&k| rows[k] != direct[k]) {
        panic!(
            "row {k} differs: file {:?}, engine {:?}",
            rows[k], direct[k]
        );
    }
}

#[test]
#[cfg_attr(
    not(gpu_tests),
    ignore = "no Vulkan driver found at build time: apt-get install mesa-vulkan-drivers"
)]
fn a_gpu_runs_spike_file_is_the_cpu_runs_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let run = |engine: &str| {
        let spikes = dir.path().join(format!("{engine}.csv"));
        let s = json_of(&culturesim(&[
            "run",
            SCENE,
            "--engine",
            engine,
            "--duration",
            "6",
            "--spikes",
            path_str(&spikes),
        ]));
        assert_eq!(s["engine"], engine);
        (std::fs::read(&spikes).unwrap(), s)
    };
    let (cpu, gpu) = (run("cpu"), run("gpu"));
    assert_consistent(&spike_rows(&dir.path().join("gpu.csv")), &gpu.1);
    assert!(cpu.0 == gpu.0, "the spike files differ");
}

#[test]
fn an_interrupted_run_leaves_a_complete_spike_file() {
    let dir = tempfile::tempdir().unwrap();
    let (lvm, spikes, summary) = (
        dir.path().join("int.lvm"),
        dir.path().join("int.spikes.csv"),
        dir.path().join("int.json"),
    );
    // Interrupt once the run is in its loop (the LVM spool is being written).
    let out = interrupt_once_spooling(
        &[
            "run",
            SCENE,
            "--engine",
            "cpu",
            "--duration",
            "100000",
            "--lvm",
            path_str(&lvm),
            "--spikes",
            path_str(&spikes),
            "--summary",
            path_str(&summary),
        ],
        std::time::Duration::from_millis(300),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(s["interrupted"], true);
    assert_consistent(&spike_rows(&spikes), &s);
    // No temporary left beside the outputs.
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "int.json",
            "int.lvm",
            "int.spikes.csv",
            "int.stimulation.csv"
        ]
    );
}

#[test]
fn a_raster_too_small_for_the_spike_file_stops_the_run_with_the_file_complete() {
    let dir = tempfile::tempdir().unwrap();
    let spikes = dir.path().join("s.csv");
    // Batches of 10 steps keeping 60 spikes each: an asynchronous culture's ~3 spikes per ms
    // (static synapses, the noise of the project's first culture: about 1 Hz from the start)
    // fit most batches, and the first that does not (a fluctuation) stops the run.
    let run = |spikes: &Path, raster: &str| {
        culturesim(&[
            "run",
            SCENE,
            "--engine",
            "cpu",
            "--duration",
            "3",
            "--set",
            "plasticity.enabled=false",
            "--set",
            "synapses.weight_exc=6",
            "--set",
            "synapses.nmda_fraction=0",
            "--set",
            "neurons.adaptation_step=0",
            "--set",
            "neurons.noise_exc=3.2",
            "--set",
            "neurons.noise_inh=1.28",
            "--set",
            "run.batch_steps=10",
            "--set",
            &format!("run.raster_capacity={raster}"),
            "--spikes",
            path_str(spikes),
        ])
    };
    let o = run(&spikes, "60");
    assert_bad_input(&o, "run.raster_capacity");
    let err = stderr(&o);
    let first: u64 = err
        .split("complete up to step ")
        .nth(1)
        .and_then(|r| r.split(';').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no step in: {err}"));
    let rows = spike_rows(&spikes);
    assert!(first > 0 && !rows.is_empty(), "stopped at once: {err}");
    assert!(rows.iter().all(|&(t, _)| t <= first), "{first}");
    assert!(rows.windows(2).all(|w| w[0] < w[1]));
    // Run with room enough, the file up to that step is the same.
    let full = dir.path().join("full.csv");
    let o = run(&full, "0");
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let upto: Vec<_> = spike_rows(&full)
        .into_iter()
        .filter(|&(t, _)| t <= first)
        .collect();
    assert_eq!(rows, upto);
}

#[test]
fn loop_writes_the_spike_file_too() {
    let dir = tempfile::tempdir().unwrap();
    let spikes = dir.path().join("loop.csv");
    let s = json_of(&culturesim(&[
        "loop",
        "scenes/closed_loop_tracking.toml",
        "--fast",
        "--engine",
        "cpu",
        "--duration",
        "2",
        "--spikes",
        path_str(&spikes),
    ]));
    assert_eq!(s["steps"], 2000);
    assert_consistent(&spike_rows(&spikes), &s);
}

#[test]
fn bad_spike_paths_are_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let run = |spikes: &str, extra: &[&str]| {
        let mut args = vec![
            "run",
            SCENE,
            "--engine",
            "cpu",
            "--duration",
            "0.1",
            "--spikes",
            spikes,
        ];
        args.extend_from_slice(extra);
        culturesim(&args)
    };
    let missing = dir.path().join("no/such/folder/s.csv");
    assert_bad_input(&run(path_str(&missing), &[]), "no/such/folder/s.csv");
    assert_bad_input(&run(path_str(dir.path()), &[]), "it is a folder");
    let same = dir.path().join("x.json");
    assert_bad_input(
        &run(path_str(&same), &["--summary", path_str(&same)]),
        "--summary and --spikes are the same file",
    );
    // Nothing was created on the way.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // A device is written through, never replaced: the run succeeds.
    let o = run("/dev/null", &[]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
}

/// `info TARGET --cells FILE` (plus `extra`), its stdout JSON and the rows of the table.
fn info_cells(target: &str, cells: &Path, extra: &[&str]) -> (serde_json::Value, Vec<String>) {
    let mut args = vec!["info", target, "--json", "--cells", path_str(cells)];
    args.extend_from_slice(extra);
    let v = json_of(&culturesim(&args));
    let text = std::fs::read_to_string(cells).expect("the cell table");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    assert_eq!(lines.remove(0), "neuron,x_um,y_um,type");
    (v, lines)
}

#[test]
fn the_cell_table_has_one_row_per_neuron_as_the_culture_has_them() {
    let dir = tempfile::tempdir().unwrap();
    let cells = dir.path().join("cells.csv");
    let (v, rows) = info_cells(SCENE, &cells, &[]);
    let culture = build(scene_with(&[])).culture;
    assert_eq!(rows.len() as u64, v["cells_alive"].as_u64().unwrap());
    assert_eq!(rows.len(), culture.cells.len());
    let dish = v["dish_um"].as_f64().unwrap();
    let mut exc = 0;
    for (k, row) in rows.iter().enumerate() {
        let f: Vec<&str> = row.split(',').collect();
        assert_eq!(f.len(), 4, "{row}");
        assert_eq!(f[0].parse::<usize>().unwrap(), k);
        let (x, y): (f32, f32) = (f[1].parse().unwrap(), f[2].parse().unwrap());
        assert!((0.0..=dish as f32).contains(&x) && (0.0..=dish as f32).contains(&y));
        // The positions read back bit for bit, and the type is the culture's.
        assert_eq!(
            (x, y),
            (culture.cells.pos_um[k].x, culture.cells.pos_um[k].y)
        );
        let want = match culture.cells.kind[k] {
            CellKind::Excitatory => "exc",
            CellKind::Inhibitory => "inh",
        };
        assert_eq!(f[3], want, "row {k}");
        exc += (f[3] == "exc") as u64;
    }
    assert_eq!(exc, v["excitatory"].as_u64().unwrap());

    // Of a culture file, the same table.
    let file = dir.path().join("c.culture");
    let o = culturesim(&["build", SCENE, "-o", path_str(&file)]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let again = dir.path().join("again.csv");
    let (_, rows_file) = info_cells(path_str(&file), &again, &[]);
    assert_eq!(rows_file, rows);
    // Overrides apply to a scene: another seed, another table.
    let (_, other) = info_cells(SCENE, &dir.path().join("s2.csv"), &["--seed", "2"]);
    assert_ne!(other, rows);
}

#[test]
fn a_cell_table_that_cannot_be_written_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere/cells.csv");
    assert_bad_input(
        &culturesim(&["info", SCENE, "--cells", path_str(&missing)]),
        "--cells",
    );
    assert!(!missing.exists());
}

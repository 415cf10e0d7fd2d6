//! Scenes: defaults, `--set`/`--seed` overrides, and validation errors that name the key, the
//! file and the line.

use culturesim::scene::{
    AdhesionSource, CultureLayout, CultureStage, Scene, SceneError, load_scene, parse_scene_text,
};

use crate::common::*;

fn parse(text: &str, sets: &[&str]) -> Result<Scene, SceneError> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    parse_scene_text(text, "test.toml", &sets, None)
}

#[test]
fn the_default_scene_is_the_paper_run_on_the_aggregated_layout() {
    let path = root().join(culturesim::scene::DEFAULT_SCENE_PATH);
    let s = load_scene(Some(&path), &[], None).unwrap().scene;
    let uniform = load_scene(Some(&uniform_scene_path()), &[], None)
        .unwrap()
        .scene;
    // The same schedule, array, backend and run as the paper's uniform scene ...
    assert_eq!(s.stimulus, uniform.stimulus);
    assert_eq!(s.electrodes, uniform.electrodes);
    assert_eq!(s.control, uniform.control);
    assert_eq!(s.run, uniform.run);
    // ... on the mature stage's aggregated culture, every culture key the layout's default.
    assert_eq!(
        Scene {
            description: s.description.clone(),
            ..Scene::for_culture(CultureStage::Mature, CultureLayout::Aggregated)
        },
        s
    );
    assert_eq!(s.plating.adhesion, AdhesionSource::Clusters);
    assert_eq!(s.growth.peak_distance_um, 120.0);
    // `--set culture.layout=uniform` turns it into the paper's uniform scene.
    let back = load_scene(Some(&path), &["culture.layout=uniform".into()], None)
        .unwrap()
        .scene;
    assert_eq!(
        Scene {
            description: uniform.description.clone(),
            ..back
        },
        uniform
    );
}

#[test]
fn the_uniform_scene_file_is_the_paper_run() {
    let s = load_scene(Some(&uniform_scene_path()), &[], None)
        .unwrap()
        .scene;
    let epochs: Vec<(f64, String)> = s
        .stimulus
        .epochs
        .iter()
        .map(|e| (e.duration_s, format!("{:?}", e.pads)))
        .collect();
    assert_eq!(epochs.len(), 5);
    assert_eq!(
        epochs.iter().map(|e| e.0).collect::<Vec<_>>(),
        vec![5.0, 20.0, 10.0, 20.0, 5.0]
    );
    assert!(epochs[1].1.contains("left") && epochs[3].1.contains("right"));
    assert_eq!(s.dish.size_um, 2500.0);
    assert_eq!(s.dish.site_um, 30.0);
    assert_eq!(s.growth.mean_out_degree, 22.0);
    assert_eq!(s.neurons.excitatory_fraction, 0.8);
    // The file restates the built-in defaults.
    assert_eq!(
        Scene {
            description: s.description.clone(),
            ..Scene::default()
        },
        s
    );
}

#[test]
fn set_and_seed_apply_after_the_file() {
    let sets: Vec<String> = [
        "plating.density_per_mm2=800",
        "plating.survival=0.5",
        "neurons.excitatory_fraction=0.7",
        "growth.model=random_walk",
        "growth.mean_out_degree=10",
        "stimulus.epochs.1.pads=[\"12\", \"13\"]",
        "run.seed=5",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let s = load_scene(Some(&uniform_scene_path()), &sets, Some(9))
        .unwrap()
        .scene;
    assert_eq!(s.plating.density_per_mm2, 800.0);
    assert_eq!(s.plating.survival, 0.5);
    assert_eq!(s.neurons.excitatory_fraction, 0.7);
    assert_eq!(s.growth.model, culturesim::scene::GrowthModel::RandomWalk);
    assert_eq!(s.growth.mean_out_degree, 10.0);
    assert_eq!(
        s.stimulus.epochs[1].pads,
        culturesim::scene::PadSet::List(vec!["12".into(), "13".into()])
    );
    // --seed comes last.
    assert_eq!(s.run.seed, 9);
}

#[test]
fn later_sets_win() {
    let s = parse("", &["plating.survival=0.2", "plating.survival=0.3"]).unwrap();
    assert_eq!(s.plating.survival, 0.3);
}

#[test]
fn unknown_keys_are_errors_that_name_them() {
    let e = parse("[plating]\ndensty_per_mm2 = 3\n", &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("densty_per_mm2") && e.contains("line 2"), "{e}");
    let e = parse("", &["plating.densty=3"]).unwrap_err().to_string();
    assert!(
        e.contains("plating.densty") && e.contains("unknown field"),
        "{e}"
    );
    let e = parse("", &["platin.density_per_mm2=3"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("platin"), "{e}");
}

#[test]
fn bad_set_syntax_is_an_error() {
    for (arg, needle) in [
        ("plating.survival", "KEY=VALUE"),
        ("=3", "dotted words"),
        ("plating..survival=1", "dotted words"),
        ("plating.survival.x=1", "is a value"),
        ("stimulus.epochs.0=3", "stimulus.epochs"),
        ("stimulus.epochs.7.duration_s=1", "no index 7"),
        ("stimulus.epochs.x.duration_s=1", "index it with a number"),
        ("plating.survival=abc", "plating.survival"),
    ] {
        let e = parse("", &[arg]).unwrap_err().to_string();
        assert!(e.contains(needle), "--set {arg}: {e}");
    }
}

#[test]
fn validation_names_key_file_and_line() {
    let text = "[dish]\nsize_um = 2500.0\n\n[plating]\nsurvival = 1.5\n";
    let e = parse(text, &[]).unwrap_err();
    assert_eq!(e.invalid_keys(), vec!["plating.survival"]);
    let msg = e.to_string();
    assert!(msg.contains("test.toml:5"), "{msg}");
    assert!(msg.contains("[0, 1]"), "{msg}");
    // From --set, the origin is the override.
    let e = parse("", &["plating.survival=-0.1"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("from --set plating.survival=-0.1"), "{e}");
}

#[test]
fn density_the_grid_cannot_hold_names_the_maximum() {
    let e = parse("", &["plating.density_per_mm2=2000"]).unwrap_err();
    assert_eq!(e.invalid_keys(), vec!["plating.density_per_mm2"]);
    let msg = e.to_string();
    // 83 × 83 sites of 30 µm on 6.25 mm².
    assert!(msg.contains("1102.2"), "{msg}");
    // Larger sites hold fewer cells.
    let msg = parse("", &["dish.site_um=50", "plating.density_per_mm2=1000"])
        .unwrap_err()
        .to_string();
    assert!(msg.contains("maximum is 400.0"), "{msg}");
}

#[test]
fn impossible_values_are_rejected() {
    for (set, key) in [
        ("dish.size_um=-1", "dish.size_um"),
        ("dish.site_um=0", "dish.site_um"),
        ("dish.site_um=3000", "dish.site_um"),
        ("plating.density_per_mm2=-5", "plating.density_per_mm2"),
        ("plating.survival=1.01", "plating.survival"),
        ("plating.roughness=0", "plating.roughness"),
        ("plating.adhesion=image", "plating.image"),
        // An image with the plasma map would be silently ignored.
        ("plating.image=\"map.png\"", "plating.image"),
        // So would clusters with another map; and discs need a size and room.
        ("plating.clusters.radius_um=200", "plating.clusters"),
        (
            "plating.clusters.spacing_um=10",
            "plating.clusters.spacing_um",
        ),
        (
            "plating.clusters.spacing_um=5000",
            "plating.clusters.spacing_um",
        ),
        ("plating.clusters.radius_um=0", "plating.clusters.radius_um"),
        (
            "plating.clusters.radius_um=1000",
            "plating.clusters.radius_um",
        ),
        (
            "plating.clusters.jitter_um=-1",
            "plating.clusters.jitter_um",
        ),
        (
            "plating.clusters.jitter_um=475",
            "plating.clusters.jitter_um",
        ),
        (
            "neurons.excitatory_fraction=-0.2",
            "neurons.excitatory_fraction",
        ),
        ("growth.mean_out_degree=-1", "growth.mean_out_degree"),
        ("growth.peak_probability=2", "growth.peak_probability"),
        ("growth.sigma_um=0", "growth.sigma_um"),
        ("growth.walk_max_steps=0", "growth.walk_max_steps"),
        ("growth.contact_radius_um=-20", "growth.contact_radius_um"),
        ("synapses.weight_exc=-6", "synapses.weight_exc"),
        ("synapses.weight_jitter=1.5", "synapses.weight_jitter"),
        (
            "synapses.conduction_velocity_um_per_ms=0",
            "synapses.conduction_velocity_um_per_ms",
        ),
        ("electrodes.radius_um=-50", "electrodes.radius_um"),
        ("electrodes.pitch_um=400", "electrodes.pitch_um"),
        ("electrodes.layout=file", "electrodes.file"),
        (
            "stimulus.epochs.0.duration_s=-5",
            "stimulus.epochs.0.duration_s",
        ),
        ("stimulus.epochs.2.pads=middle", "stimulus.epochs.2.pads"),
        // Listed pads are checked against the array when the scene loads, with their line.
        (
            "stimulus.epochs.1.pads=[\"12\", \"99\"]",
            "stimulus.epochs.1.pads",
        ),
        (
            "control.templates.0.pads=[\"99\"]",
            "control.templates.0.pads",
        ),
        ("electrodes.reference=\"99\"", "electrodes.reference"),
        ("stimulus.pulse_width_ms=200", "stimulus.pulse_width_ms"),
        ("stimulus.source=lvm", "stimulus.lvm_file"),
        ("backend.notch_hz=55", "backend.notch_hz"),
        ("detector.window=0", "detector.window"),
        ("control.period_s=0", "control.period_s"),
        ("arm.yaw_max_deg=-100", "arm.yaw_max_deg"),
        ("camera.fov_deg=180", "camera.fov_deg"),
        ("run.duration_s=0", "run.duration_s"),
        ("dish.size_um=nan", "dish.size_um"),
        ("control.templates.0.value=2", "control.templates.0.value"),
        (
            "control.templates.1.name=\"left\"",
            "control.templates.1.name",
        ),
        (
            "control.templates.0.pads=middle",
            "control.templates.0.pads",
        ),
        ("control.templates=[]", "control.templates"),
    ] {
        let e = parse("", &[set]).unwrap_err();
        let keys = e.invalid_keys();
        assert!(keys.contains(&key), "--set {set}: expected {key}, got {e}");
    }
}

#[test]
fn every_shipped_scene_loads() {
    for entry in std::fs::read_dir(root().join("scenes")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            load_scene(Some(&path), &[], None)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
    }
}

#[test]
fn printed_scene_round_trips() {
    let o = culturesim(&["scene", "scenes/paper_left_right.toml", "--seed", "4"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let printed = stdout(&o);
    let again = parse(&printed, &[]).unwrap();
    let path = root().join("scenes/paper_left_right.toml");
    let want = load_scene(Some(&path), &[], Some(4)).unwrap().scene;
    assert_eq!(again, want);
    assert_eq!(again.culture.layout, CultureLayout::Aggregated);
}

// ------------------------------------------------------------------ hardening

/// The first validation error's text (key and message).
fn invalid(sets: &[&str]) -> String {
    match parse("", sets) {
        Err(e @ SceneError::Invalid { .. }) => e.to_string(),
        other => panic!("{sets:?}: expected a validation error, got {other:?}"),
    }
}

/// Class 2: sizes inside every cap that would need tens of GiB are refused before any
/// allocation, naming the key and the memory.
#[test]
fn sizes_that_need_more_memory_than_the_machine_are_refused_early() {
    let t = std::time::Instant::now();
    let m = invalid(&["dish.size_um=1000000"]);
    assert!(
        m.contains("plating.density_per_mm2") && m.contains("GiB"),
        "{m}"
    );
    // A fine site grid is the other large buffer (the plasma fractal's f64 grid); whether it
    // exceeds a machine depends on the machine, so its estimate is checked here.
    let mut fine = Scene::default();
    fine.dish.size_um = 1.9e6;
    fine.plating.density_per_mm2 = 0.001;
    let e = culturesim::scene::memory::estimate(&fine);
    assert_eq!(e.key, culturesim::scene::memory::Dominant::Sites);
    assert!(e.bytes > 40.0 * (1u64 << 30) as f64, "{e:?}");
    // bench's enlarged dish goes through the same check at build.
    let big = Scene::default().scaled_to_neurons(1 << 40);
    let e = culturesim::culture::build(&culturesim::scene::LoadedScene::from_scene(big))
        .expect_err("refused");
    assert!(e.to_string().contains("GiB"), "{e}");
    // Refused before any allocation: building it would take tens of GiB and minutes.
    assert!(
        t.elapsed().as_secs_f64() < 60.0,
        "not early: {:?}",
        t.elapsed()
    );
}

/// Class 5: a conduction velocity whose delays the engines cannot hold is refused at
/// validation, naming the key (it used to be stored as 65 535 ms and refused only by `run`).
#[test]
fn delays_beyond_the_engines_are_refused_at_validation() {
    let m = invalid(&["synapses.conduction_velocity_um_per_ms=0.5"]);
    assert!(
        m.contains("synapses.conduction_velocity_um_per_ms") && m.contains("255"),
        "{m}"
    );
    // 600 µm of Gaussian reach at 3 µm/ms is 200 ms: fine.
    assert!(parse("", &["synapses.conduction_velocity_um_per_ms=3"]).is_ok());
}

/// Class 6: every rate and count has an upper bound.
#[test]
fn rates_and_counts_have_upper_bounds() {
    for (set, key) in [
        ("camera.fps=1e9", "camera.fps"),
        ("stimulus.pulse_rate_hz=1e6", "stimulus.pulse_rate_hz"),
        ("detector.window=4000000000", "detector.window"),
        ("growth.walk_max_steps=4000000000", "growth.walk_max_steps"),
        ("growth.walk_max_walks=4000000000", "growth.walk_max_walks"),
        ("loop.duration_s=1e300", "loop.duration_s"),
        ("run.duration_s=1e300", "run.duration_s"),
        ("control.period_s=1e300", "control.period_s"),
        (
            "stimulus.epochs.0.duration_s=1e300",
            "stimulus.epochs.0.duration_s",
        ),
    ] {
        let m = invalid(&[set]);
        assert!(m.contains(key), "{set}: {m}");
    }
}

// ------------------------------------------------------------------ pharmacology

/// CNQX washed in from 60 s over 30 s (lines 1–5), then washed out from 80 s (lines 7–10).
const OVERLAPPING: &str = "[[pharmacology.applications]]\ndrug = \"cnqx\"\nconcentration = 10.0\n\
                           start_s = 60.0\nwash_in_s = 30.0\n\n[[pharmacology.applications]]\n\
                           drug = \"cnqx\"\nconcentration = 0.0\nstart_s = 80.0\n";

#[test]
fn a_pharmacology_table_and_its_schedule_load() {
    let text = "[pharmacology]\nbicuculline_um = 10\n\n[[pharmacology.applications]]\n\
                drug = \"cnqx\"\nconcentration = 10.0\nstart_s = 60.0\nwash_in_s = 30.0\n\n\
                [[pharmacology.applications]]\ndrug = \"ttx\"\nconcentration = 1000\n\
                start_s = 100\n";
    let p = parse(text, &[]).unwrap().pharmacology;
    assert_eq!(p.bicuculline_um, 10.0);
    assert_eq!(p.applications.len(), 2);
    // wash_in_s defaults to 0: a step.
    assert_eq!(p.applications[1].wash_in_s, 0.0);
    assert_eq!(p.concentrations_at(75.0), [10.0, 5.0, 0.0, 0.0]);
    assert_eq!(p.concentrations_at(100.0), [10.0, 10.0, 0.0, 1000.0]);
    // The uniform scene has no drug; --set adds one, or a whole schedule inline.
    let d = scene_with(&[]).pharmacology;
    assert!(d.is_constant() && d.concentrations_at(30.0) == [0.0; 4]);
    let p = parse(
        "",
        &[
            "pharmacology.apv_um=50",
            "pharmacology.applications=[{drug = \"apv\", concentration = 0, start_s = 5, \
             wash_in_s = 10}]",
        ],
    )
    .unwrap()
    .pharmacology;
    assert_eq!(p.concentrations_at(10.0)[2], 25.0);
}

#[test]
fn bad_pharmacology_names_the_key_and_its_line() {
    let e = parse(OVERLAPPING, &[]).unwrap_err();
    assert_eq!(
        e.invalid_keys(),
        vec!["pharmacology.applications.1.start_s"]
    );
    let msg = e.to_string();
    assert!(msg.contains("test.toml:10"), "{msg}");
    assert!(msg.contains("overlaps application 0"), "{msg}");
    // Touching is not overlapping.
    let touching = OVERLAPPING.replace("start_s = 80.0", "start_s = 90.0");
    parse(&touching, &[]).unwrap();
    for (set, key, needle) in [
        ("pharmacology.ttx_nm=-1", "pharmacology.ttx_nm", "negative"),
        ("pharmacology.cnqx_um=nan", "pharmacology.cnqx_um", "finite"),
        ("pharmacology.apv_um=5000", "pharmacology.apv_um", "1000 µM"),
        (
            "pharmacology.ttx_nm=20000",
            "pharmacology.ttx_nm",
            "10000 nM",
        ),
        (
            "pharmacology.applications=[{drug = \"ttx\", concentration = 5, start_s = -1}]",
            "pharmacology.applications.0.start_s",
            "in the past",
        ),
        (
            "pharmacology.applications=[{drug = \"ttx\", concentration = -5, start_s = 1}]",
            "pharmacology.applications.0.concentration",
            "negative",
        ),
        (
            "pharmacology.applications=[{drug = \"apv\", concentration = 5, start_s = 1, \
             wash_in_s = -2}]",
            "pharmacology.applications.0.wash_in_s",
            "[0, 10000000]",
        ),
        // Two steps of one drug at the same instant.
        (
            "pharmacology.applications=[{drug = \"apv\", concentration = 5, start_s = 1}, \
             {drug = \"apv\", concentration = 9, start_s = 1}]",
            "pharmacology.applications.1.start_s",
            "starts at 1 s, as application 0 does",
        ),
    ] {
        let e = invalid(&[set]);
        assert!(e.contains(key) && e.contains(needle), "--set {set}: {e}");
    }
    // Two drugs may overlap each other.
    parse(
        "",
        &[
            "pharmacology.applications=[{drug = \"apv\", concentration = 5, start_s = 1, \
           wash_in_s = 10}, {drug = \"cnqx\", concentration = 9, start_s = 2}]",
        ],
    )
    .unwrap();
    // An unknown drug or key is refused with its line.
    let e = parse(
        "[[pharmacology.applications]]\ndrug = \"nbqx\"\nconcentration = 1\nstart_s = 0\n",
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("nbqx") && e.contains("line 2"), "{e}");
    let e = parse("[pharmacology]\nnbqx_um = 1\n", &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("nbqx_um") && e.contains("line 2"), "{e}");
}

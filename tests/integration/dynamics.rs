//! The culture's slow dynamics from the outside: stages and their precedence, bad keys, and the
//! drugs' effects on the default culture (fixed seeds; the README's "Validation" table reports
//! the same statistics over more seeds).

use culturesim::scene::{AdhesionSource, CultureLayout, CultureStage, Scene, parse_scene_text};

use crate::common::*;

#[test]
fn a_stage_sets_the_defaults_and_written_keys_override_it() {
    let young = parse_scene_text("[culture]\nstage = \"young\"\n", "young", &[], None).unwrap();
    let base = Scene::for_stage(CultureStage::Young);
    assert_eq!(young.synapses.weight_inh, base.synapses.weight_inh);
    assert_ne!(
        young.synapses.weight_inh,
        Scene::default().synapses.weight_inh
    );
    let text = "[culture]\nstage = \"young\"\n[synapses]\nweight_inh = 9.0\n";
    let written = parse_scene_text(text, "young", &[], None).unwrap();
    assert_eq!(written.synapses.weight_inh, 9.0);
    assert_eq!(written.neurons.noise_exc, base.neurons.noise_exc);
    // --set culture.stage picks the stage too, and a --set key beats it.
    let set = parse_scene_text(
        "",
        "none",
        &[
            "culture.stage=senescent".into(),
            "growth.mean_out_degree=17".into(),
        ],
        None,
    )
    .unwrap();
    assert_eq!(set.culture.stage, CultureStage::Senescent);
    assert_eq!(set.growth.mean_out_degree, 17.0);
    assert_eq!(
        set.neurons.adaptation_step,
        Scene::for_stage(CultureStage::Senescent)
            .neurons
            .adaptation_step
    );
    // The default stage is the Rust defaults.
    assert_eq!(Scene::for_stage(CultureStage::Mature), Scene::default());
    // The layout: the aggregated one plates on discs with short connections, keeps each
    // stage's fast pulse at a larger NMDA-like share, and gives the senescent stage the
    // paper's reach; written keys beat it too.
    let agg = parse_scene_text("[culture]\nlayout = \"aggregated\"\n", "agg", &[], None).unwrap();
    assert_eq!(agg.plating.adhesion, AdhesionSource::Clusters);
    assert_eq!(agg.growth.peak_distance_um, 120.0);
    assert_eq!(agg.synapses.nmda_fraction, 0.45);
    assert_eq!(agg.synapses.weight_exc, 26.7); // 21 · 0.7 / 0.55, to 0.1
    let old = Scene::for_culture(CultureStage::Senescent, CultureLayout::Aggregated);
    assert_eq!(old.growth.peak_distance_um, 200.0);
    assert_eq!(old.growth.mean_out_degree, 14.0);
    assert_eq!(old.synapses.weight_exc, 43.3); // 34 · 0.7 / 0.55
    let text = "[culture]\nlayout = \"aggregated\"\n[plating]\nadhesion = \"plasma\"\n";
    let plasma = parse_scene_text(text, "agg", &[], None).unwrap();
    assert_eq!(plasma.plating.adhesion, AdhesionSource::Plasma);
    assert_eq!(
        plasma.plating.clusters, None,
        "the layout's discs go with its adhesion"
    );
    assert_eq!(plasma.growth.peak_distance_um, 120.0);
    let back = parse_scene_text(text, "agg", &["culture.layout=uniform".into()], None).unwrap();
    assert_eq!(back.growth.peak_distance_um, 200.0);
    assert_eq!(
        Scene::for_culture(CultureStage::Young, CultureLayout::Uniform),
        Scene::for_stage(CultureStage::Young)
    );
}

#[test]
fn bad_dynamics_keys_are_errors_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, "[culture]\nstage = \"ancient\"\n").unwrap();
    let o = culturesim(&["scene", path_str(&file)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("ancient") && stderr(&o).contains("line 2"),
        "{}",
        stderr(&o)
    );
    std::fs::write(&file, "[culture]\n\nlayout = \"round\"\n").unwrap();
    let o = culturesim(&["scene", path_str(&file)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("round") && stderr(&o).contains("line 3"),
        "{}",
        stderr(&o)
    );
    let o = culturesim(&["scene", "--set", "culture.layout=square"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("culture.layout") && stderr(&o).contains("square"),
        "{}",
        stderr(&o)
    );
    for (set, key) in [
        ("plasticity.ei.u=1.5", "plasticity.ei.u"),
        ("plasticity.ee.tau_rec_ms=-1", "plasticity.ee.tau_rec_ms"),
        ("plasticity.ii.tau_fac_ms=1e6", "plasticity.ii.tau_fac_ms"),
        ("synapses.nmda_fraction=1.0", "synapses.nmda_fraction"),
        ("synapses.nmda_tau_ms=0", "synapses.nmda_tau_ms"),
        ("neurons.adaptation_step=-0.1", "neurons.adaptation_step"),
        ("neurons.adaptation_tau_ms=nan", "neurons.adaptation_tau_ms"),
        ("neurons.adaptation_jitter=2", "neurons.adaptation_jitter"),
        (
            "neurons.pacemaker_fraction=-0.5",
            "neurons.pacemaker_fraction",
        ),
        ("neurons.pacemaker=clockwork", "neurons.pacemaker"),
        ("culture.stage=old", "culture.stage"),
    ] {
        let o = culturesim(&["scene", "scenes/paper_left_right.toml", "--set", set]);
        assert_eq!(o.status.code(), Some(2), "{set}: {}", stderr(&o));
        assert!(stderr(&o).contains(key), "{set}: {}", stderr(&o));
    }
    let o = culturesim(&[
        "scene",
        "scenes/paper_left_right.toml",
        "--set",
        "neurons.model=lif",
        "--set",
        "pharmacology.ttx_nm=10",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("pharmacology.ttx_nm"), "{}", stderr(&o));
}

#[test]
fn ttx_silences_the_culture_even_under_stimulation() {
    // 30 s of the paper schedule: 5 s quiet, then 25 s of left pulses.
    let paper = "scenes/paper_left_right.toml";
    let control = run_scene(paper, "30", "1", &[]);
    assert!(control["spikes_total"].as_u64().unwrap() > 10_000);
    let ttx = run_scene(paper, "30", "1", &["pharmacology.ttx_nm=1000"]);
    assert_eq!(ttx["spikes_total"], 0, "TTX 1 µM");
    // Washed in during the run: spikes before, none once the block is nearly complete
    // (at 11 s: 1000 nM, 0.8 % of the sodium conductance left).
    let dir = tempfile::tempdir().unwrap();
    let spikes = dir.path().join("spikes.csv");
    let o = culturesim(&[
        "run",
        "scenes/paper_left_right.toml",
        "--engine",
        "cpu",
        "--duration",
        "30",
        "--spikes",
        path_str(&spikes),
        "--set",
        "pharmacology.applications=[{drug = \"ttx\", concentration = 1000.0, start_s = 10.0, \
         wash_in_s = 1.0}]",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&spikes).unwrap();
    let times: Vec<u64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(
        times.iter().filter(|&&t| t < 10_000).count() > 1000,
        "{} spikes",
        times.len()
    );
    let after = times.iter().filter(|&&t| t > 11_000).count();
    assert_eq!(after, 0, "spikes after the wash-in");
}

/// `culturesim run` of `scene` (unstimulated control or the probe) with `sets`; the summary.
fn run_scene(scene: &str, seconds: &str, seed: &str, sets: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "run",
        scene,
        "--engine",
        "cpu",
        "--duration",
        seconds,
        "--seed",
        seed,
    ];
    for s in sets {
        args.extend(["--set", s]);
    }
    let o = culturesim(&args);
    assert!(o.status.success(), "{sets:?}: {}", stderr(&o));
    json_of(&o)
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

#[test]
fn the_default_culture_bursts_within_the_published_ranges() {
    // The shipped scenes' culture (aggregated layout) on two seeds, and the paper's uniformly
    // plated one on a third.
    for (seed, layout) in [("1", "aggregated"), ("2", "aggregated"), ("3", "uniform")] {
        let set = format!("culture.layout={layout}");
        let s = run_scene("scenes/control_no_stimulation.toml", "300", seed, &[&set]);
        let b = &s["bursts"]["neurons"];
        let what = format!("seed {seed}, {layout}: {b}");
        if layout == "aggregated" {
            // Bursts of varying extent: some stay in a few aggregates, some take most of the
            // dish (the paper: "localized to one region, spread across the culture").
            let r = &b["recruitment"];
            assert!(f(&r["p10"]) < 0.5, "local bursts; {what}");
            assert!(f(&r["p90"]) > 0.7, "dish-wide bursts; {what}");
        }
        let rate = f(&s["mean_rate_hz"]);
        assert!((0.1..=5.0).contains(&rate), "rate {rate} Hz; {what}");
        let per_min = f(&b["rate_per_min"]);
        assert!(
            (1.0..=30.0).contains(&per_min),
            "{per_min} bursts/min; {what}"
        );
        let dur = f(&b["median_duration_ms"]);
        assert!((50.0..=1500.0).contains(&dur), "median {dur} ms; {what}");
        assert!(f(&b["burstiness_index"]) >= 0.4, "{what}");
        assert!(f(&b["fraction_in_bursts"]) >= 0.3, "{what}");
        assert!(f(&b["recruitment"]["p50"]) >= 0.1, "{what}");
        let cv = f(&b["ibi_cv"]);
        assert!((0.3..=1.5).contains(&cv), "IBI CV {cv}; {what}");
    }
}

/// The README's variant of the uniform layout (Culture layouts): excitation at the edge of
/// ignition, a busier background and slow E→E recovery give bursts of varying extent — some
/// local, most dish-wide — while every other statistic stays in its published range.
#[test]
fn a_culture_at_the_edge_of_ignition_bursts_with_varying_extent() {
    let variant = [
        "neurons.noise_exc=2.5",
        "neurons.noise_inh=1.0",
        "synapses.weight_exc=16",
        "plasticity.ee.tau_rec_ms=5000",
    ];
    let uniform = "culture.layout=uniform";
    let variant = [&[uniform][..], &variant[..]].concat();
    let s = run_scene("scenes/control_no_stimulation.toml", "300", "1", &variant);
    let b = &s["bursts"]["neurons"];
    let r = &b["recruitment"];
    assert!(f(&r["p10"]) < 0.5, "local bursts: {b}");
    assert!(f(&r["p50"]) > 0.5, "dish-wide bursts: {b}");
    assert!((1.0..=30.0).contains(&f(&b["rate_per_min"])), "{b}");
    assert!(f(&b["burstiness_index"]) >= 0.4, "{b}");
    assert!((0.3..=1.5).contains(&f(&b["ibi_cv"])), "{b}");
    // The uniform culture's bursts are all dish-wide (the shortfall the variant answers).
    let d = run_scene("scenes/control_no_stimulation.toml", "300", "1", &[uniform]);
    assert!(
        f(&d["bursts"]["neurons"]["recruitment"]["p10"]) > 0.9,
        "{}",
        d["bursts"]
    );
}

#[test]
fn drugs_move_the_culture_in_the_published_directions() {
    let scene = "scenes/control_no_stimulation.toml";
    let control = run_scene(scene, "120", "3", &[]);
    let bic = run_scene(scene, "120", "3", &["pharmacology.bicuculline_um=10"]);
    let apv = run_scene(scene, "120", "3", &["pharmacology.apv_um=50"]);
    let both = run_scene(
        scene,
        "120",
        "3",
        &["pharmacology.cnqx_um=10", "pharmacology.apv_um=50"],
    );
    let ttx = run_scene(scene, "120", "3", &["pharmacology.ttx_nm=1000"]);
    let nb = |s: &serde_json::Value| s["bursts"]["neurons"]["count"].as_u64().unwrap_or(0);
    assert!(nb(&control) >= 5, "control: {}", control["bursts"]);
    // Bicuculline (GABA_A block): more activity, still bursting.
    assert!(
        f(&bic["mean_rate_hz"]) > f(&control["mean_rate_hz"]),
        "bicuculline {} vs control {} Hz",
        bic["mean_rate_hz"],
        control["mean_rate_hz"]
    );
    assert!(nb(&bic) >= 5, "bicuculline: {}", bic["bursts"]);
    // APV (NMDA block): bursts stay but are shorter (Teppola et al. 2019).
    let d = |s: &serde_json::Value| f(&s["bursts"]["neurons"]["median_duration_ms"]);
    assert!(nb(&apv) >= 5, "APV: {}", apv["bursts"]);
    assert!(
        d(&apv) < 0.7 * d(&control),
        "APV {} vs {} ms",
        d(&apv),
        d(&control)
    );
    // CNQX + APV: no network bursts; TTX: silence.
    assert_eq!(nb(&both), 0, "CNQX + APV: {}", both["bursts"]);
    assert_eq!(ttx["spikes_total"], 0);
}

#[test]
fn a_single_pulse_evokes_a_late_network_response_that_cnqx_and_apv_remove() {
    // 10 s quiet, then 0.25 Hz pulses on pad 44: ten pulses in 50 s.
    let probe = "scenes/probe_single_pulses.toml";
    let control = run_scene(probe, "50", "1", &[]);
    let blocked = run_scene(
        probe,
        "50",
        "1",
        &["pharmacology.cnqx_um=10", "pharmacology.apv_um=50"],
    );
    let n = |s: &serde_json::Value, side: &str, w: &str| f(&s["evoked"][0]["neurons"][side][w]);
    // The early response near the pad, directly evoked, with and without synapses.
    assert!(n(&control, "near", "early_hz") > 10.0 * n(&control, "near", "pre_hz"));
    assert!(n(&blocked, "near", "early_hz") > 10.0 * n(&blocked, "near", "pre_hz").max(0.1));
    // The late (25–300 ms) reverberating response far from the pad ...
    let (late, pre) = (n(&control, "far", "late_hz"), n(&control, "far", "pre_hz"));
    assert!(
        late > 3.0 * pre && late > 1.0,
        "far late {late} Hz, pre {pre} Hz"
    );
    // ... is gone with the glutamate receptors blocked.
    let late_b = n(&blocked, "far", "late_hz");
    assert!(
        late_b < 0.1 * late,
        "far late with CNQX + APV: {late_b} Hz vs {late} Hz"
    );
}

#[test]
fn the_stages_differ_as_the_literature_describes() {
    let quiet = "scenes/control_no_stimulation.toml";
    let per_min = |s: &serde_json::Value| f(&s["bursts"]["neurons"]["rate_per_min"]);
    let mature = run_scene(quiet, "300", "4", &[]);
    // Young: near-continuous, epileptiform activity ...
    let young = run_scene(quiet, "60", "4", &["culture.stage=young"]);
    assert!(
        f(&young["mean_rate_hz"]) > 5.0,
        "young: {}",
        young["mean_rate_hz"]
    );
    assert!(per_min(&young) > 60.0, "young: {}", young["bursts"]);
    // ... that hides the response to a single pulse far from the pad.
    let probe = run_scene(
        "scenes/probe_single_pulses.toml",
        "50",
        "4",
        &["culture.stage=young"],
    );
    let far = &probe["evoked"][0]["neurons"]["far"];
    assert!(
        f(&far["late_hz"]) < 1.5 * f(&far["pre_hz"]),
        "young, far from the pad: {far}"
    );
    // Senescent: rarer bursts than the mature culture's, every one dish-wide.
    let old = run_scene(quiet, "300", "4", &["culture.stage=senescent"]);
    assert!(
        per_min(&old) < 0.8 * per_min(&mature),
        "senescent {} vs mature {} bursts/min",
        per_min(&old),
        per_min(&mature)
    );
    assert!(f(&old["bursts"]["neurons"]["recruitment"]["p10"]) > 0.9);
    // The same on the paper's uniform layout (README, "Culture stages").
    let uniform = "culture.layout=uniform";
    let mature = run_scene(quiet, "120", "4", &[uniform]);
    let young = run_scene(quiet, "60", "4", &[uniform, "culture.stage=young"]);
    assert!(
        f(&young["mean_rate_hz"]) > 5.0 && per_min(&young) > 60.0,
        "uniform young: {young}"
    );
    let old = run_scene(quiet, "120", "4", &[uniform, "culture.stage=senescent"]);
    assert!(
        per_min(&old) < 0.8 * per_min(&mature),
        "uniform senescent {} vs mature {} bursts/min",
        per_min(&old),
        per_min(&mature)
    );
    assert!(f(&old["bursts"]["neurons"]["recruitment"]["p10"]) > 0.9);
}

/// A culture in aggregates (the summary `s` of 300 s spontaneous, then single pulses): some
/// bursts stay in one or a few aggregates, others take most of the dish, within the published
/// ranges, and a pulse starts the late network response far from the pad.
fn aggregates_burst_and_answer(s: &serde_json::Value, seed: &str) {
    let b = &s["epochs"][0]["bursts"]["neurons"];
    let r = &b["recruitment"];
    assert!(f(&r["p10"]) < 0.5, "seed {seed}, local bursts: {b}");
    assert!(f(&r["p90"]) > 0.7, "seed {seed}, dish-wide bursts: {b}");
    assert!((1.0..=30.0).contains(&f(&b["rate_per_min"])), "{b}");
    assert!(f(&b["burstiness_index"]) >= 0.4, "{b}");
    assert!(f(&b["fraction_in_bursts"]) >= 0.3, "{b}");
    assert!((0.3..=1.5).contains(&f(&b["ibi_cv"])), "{b}");
    assert!((0.1..=5.0).contains(&f(&s["epochs"][0]["rate_hz"])), "{s}");
    let far = &s["evoked"][0]["neurons"]["far"];
    let (late, pre) = (f(&far["late_hz"]), f(&far["pre_hz"]));
    assert!(late > 3.0 * pre && late > 1.0, "seed {seed}, far: {far}");
}

/// The same under CNQX + APV (`blocked`): no late phase far away, no network burst, and the
/// direct response at the pad left.
fn no_late_phase_under_a_synaptic_block(blocked: &serde_json::Value) {
    let e = &blocked["evoked"][0]["neurons"];
    assert!(f(&e["far"]["late_hz"]) < 0.5, "{e}");
    assert!(
        f(&e["near"]["early_hz"]) > 10.0 * f(&e["near"]["pre_hz"]).max(0.1),
        "{e}"
    );
    assert_eq!(
        blocked["bursts"]["neurons"]["count"], 0,
        "{}",
        blocked["bursts"]
    );
}

#[test]
fn an_aggregated_culture_bursts_with_varying_extent_answers_drugs_and_a_pulse_and_moves_the_arm() {
    // The shipped scenes' culture, small aggregates under the array
    // (scenes/aggregated_culture.toml: 300 s spontaneous, then 120 s of single pulses on pad 44;
    // scenes/paper_left_right.toml: the paper's experiment on the same culture).
    for seed in ["1", "2"] {
        let s = run_scene("scenes/aggregated_culture.toml", "420", seed, &[]);
        aggregates_burst_and_answer(&s, seed);
        let b = &s["epochs"][0]["bursts"]["neurons"];
        // The paper's experiment: left stimulation turns the arm left, right stimulation right.
        let paper = run_scene("scenes/paper_left_right.toml", "60", seed, &[]);
        let at = |t: f64| {
            paper["total_motion"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| (f(&p[0]), f(&p[1])))
                .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
                .unwrap()
                .1
        };
        let (left, right) = (at(25.0) - at(5.0), at(55.0) - at(35.0));
        assert!(
            left < -50.0 && right > 50.0,
            "seed {seed}: left {left}, right {right}"
        ); // APV shortens the bursts: the NMDA-like current sustains them.
        let apv = run_scene(
            "scenes/aggregated_culture.toml",
            "300",
            seed,
            &["pharmacology.apv_um=50"],
        );
        let (with, without) = (
            f(&apv["bursts"]["neurons"]["median_duration_ms"]),
            f(&b["median_duration_ms"]),
        );
        assert!(
            with < 0.8 * without,
            "seed {seed}: APV {with} ms, control {without} ms"
        );
    }
    // CNQX + APV remove the late phase.
    let blocked = run_scene(
        "scenes/aggregated_culture.toml",
        "420",
        "1",
        &["pharmacology.cnqx_um=10", "pharmacology.apv_um=50"],
    );
    no_late_phase_under_a_synaptic_block(&blocked);
}

#[test]
fn a_clustered_culture_bursts_with_varying_extent_and_answers_a_pulse_far_away() {
    // Nine aggregates (scenes/clustered_culture.toml): 300 s spontaneous, then 120 s of single
    // pulses on pad 44, which lies on the central aggregate.
    let scene = "scenes/clustered_culture.toml";
    for seed in ["1", "2"] {
        let s = run_scene(scene, "420", seed, &[]);
        aggregates_burst_and_answer(&s, seed);
    }
    // CNQX + APV remove the late phase.
    let blocked = run_scene(
        scene,
        "420",
        "1",
        &["pharmacology.cnqx_um=10", "pharmacology.apv_um=50"],
    );
    no_late_phase_under_a_synaptic_block(&blocked);
}

//! The binary's commands: build, info (text and JSON, of a culture file or a scene), scene,
//! --map, and exit codes for bad input.

use std::path::Path;
use std::process::Output;

use crate::common::*;

/// The scene most tests build.
const SCENE: &str = "scenes/paper_left_right.toml";

/// A `culturesim` command line: a subcommand with its common arguments, then the flags a test
/// is about, then [`Cli::run`].
struct Cli {
    args: Vec<String>,
}

impl Cli {
    /// Exactly these arguments (a command line that is wrong on purpose).
    fn raw(args: &[&str]) -> Cli {
        Cli {
            args: args.iter().map(|a| a.to_string()).collect(),
        }
    }

    /// `build SCENE -o OUT`.
    fn build(scene: impl AsRef<Path>, out: &Path) -> Cli {
        Cli::raw(&["build", path_str(scene.as_ref()), "-o", path_str(out)])
    }

    /// `info TARGET` (a culture file or a scene).
    fn info(target: impl AsRef<Path>) -> Cli {
        Cli::raw(&["info", path_str(target.as_ref())])
    }

    fn flag(mut self, name: &str, value: &str) -> Cli {
        self.args.extend([name.to_string(), value.to_string()]);
        self
    }

    /// `--set KEY=VALUE`.
    fn set(self, assignment: &str) -> Cli {
        self.flag("--set", assignment)
    }

    /// `--seed N` (text, so that bad seeds can be passed).
    fn seed(self, seed: &str) -> Cli {
        self.flag("--seed", seed)
    }

    /// `--map PNG`.
    fn map(self, png: &Path) -> Cli {
        self.flag("--map", path_str(png))
    }

    /// `--json`.
    fn json(mut self) -> Cli {
        self.args.push("--json".into());
        self
    }

    /// Run the binary from the repository root.
    fn run(&self) -> Output {
        let args: Vec<&str> = self.args.iter().map(String::as_str).collect();
        culturesim(&args)
    }
}

#[test]
fn build_then_info_json_has_the_contract_keys() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper.culture");
    let o = Cli::build(SCENE, &out).run();
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let o = Cli::info(&out).json().run();
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    for key in [
        "cells_plated",
        "cells_alive",
        "excitatory",
        "inhibitory",
        "synapses",
        "mean_out_degree",
        "mean_connection_length_um",
        "electrodes",
        "seed",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    assert_eq!(v["electrodes"], 60);
    assert_eq!(v["seed"], 1);
    let alive = v["cells_alive"].as_u64().unwrap();
    assert_eq!(
        alive,
        v["excitatory"].as_u64().unwrap() + v["inhibitory"].as_u64().unwrap()
    );
    let mean = v["mean_out_degree"].as_f64().unwrap();
    let syn = v["synapses"].as_f64().unwrap();
    assert!((mean - syn / alive as f64).abs() < 1e-9);
    // Text output says the same numbers.
    let o = Cli::info(&out).run();
    assert_eq!(code(&o), 0);
    assert!(stdout(&o).contains(&format!("{alive}")));
}

#[test]
fn info_of_a_scene_builds_it_in_memory_with_overrides() {
    let o = Cli::info(SCENE)
        .json()
        .set("plating.density_per_mm2=500")
        .seed("3")
        .run();
    let v = json_of(&o);
    assert_eq!(v["seed"], 3);
    let plated = v["cells_plated"].as_f64().unwrap();
    assert!((plated - 3125.0).abs() < 300.0, "{plated}");
}

#[test]
fn build_json_and_map() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.culture");
    let png = dir.path().join("m.png");
    let o = Cli::build(SCENE, &out).map(&png).json().run();
    let v = json_of(&o);
    assert!(v["synapses"].as_u64().unwrap() > 10_000);
    let img = image::open(&png).expect("map is a PNG").to_rgb8();
    assert_eq!(img.width(), 1024);
    // Both cell colours and the white pads are drawn.
    let has = |want: [u8; 3]| img.pixels().any(|p| p.0 == want);
    assert!(has([235, 80, 60]) && has([70, 150, 255]) && has([255, 255, 255]));
    let svg = dir.path().join("m.svg");
    let o = culturesim(&[
        "build",
        "scenes/paper_left_right.toml",
        "-o",
        path_str(&out),
        "--map",
        path_str(&svg),
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.contains("µm") && text.contains("cells ("));
}

#[test]
fn bad_input_exits_2_with_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.culture");
    let build = || Cli::build(SCENE, &out);
    assert_bad_input(&build().set("plating.density_per_mm2=5000").run(), "1102.2");
    assert_bad_input(
        &build().set("plating.survival=1.5").run(),
        "plating.survival",
    );
    assert_bad_input(&build().set("growth.model=spiral").run(), "growth.model");
    assert_bad_input(&build().set("nonsense").run(), "KEY=VALUE");
    assert_bad_input(&Cli::build("missing.toml", &out).run(), "missing.toml");
    assert_bad_input(&build().seed("-4").run(), "-4");
    assert_bad_input(&Cli::raw(&["build", SCENE]).run(), "--output");
    assert_bad_input(&Cli::raw(&["frobnicate"]).run(), "frobnicate");
    // A scene with a syntax error names the file and line.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[plating]\nsurvival = 0.5\ndensity_per_mm2 = \n").unwrap();
    assert_bad_input(&Cli::build(&bad, &out).run(), "line 3");
    // A scene whose value is out of range names file:line.
    std::fs::write(&bad, "[plating]\n\nsurvival = 1.5\n").unwrap();
    assert_bad_input(&Cli::build(&bad, &out).run(), "bad.toml:3");
    // Pads that the array lacks.
    assert_bad_input(
        &build().set("stimulus.epochs.1.pads=[\"12\", \"99\"]").run(),
        "no electrode named `99`",
    );
    // An image that is not an image.
    let notpng = dir.path().join("fake.png");
    std::fs::write(&notpng, b"not a png at all").unwrap();
    assert_bad_input(
        &build()
            .set("plating.adhesion=image")
            .set(&format!("plating.image=\"{}\"", path_str(&notpng)))
            .run(),
        "plating.image",
    );
    // --set on an already built culture.
    let good = dir.path().join("good.culture");
    assert_eq!(code(&Cli::build(SCENE, &good).run()), 0);
    assert_bad_input(
        &Cli::info(&good).set("plating.survival=0.3").run(),
        "culture file",
    );
    assert!(!out.exists(), "a failed build wrote its output");
}

#[test]
fn bad_pharmacology_exits_2_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let drugs = dir.path().join("drugs.toml");
    // CNQX washed in from 60 s over 30 s, washed out from 80 s (line 10): an overlap.
    std::fs::write(
        &drugs,
        "[[pharmacology.applications]]\ndrug = \"cnqx\"\nconcentration = 10.0\nstart_s = 60.0\n\
         wash_in_s = 30.0\n\n[[pharmacology.applications]]\ndrug = \"cnqx\"\n\
         concentration = 0.0\nstart_s = 80.0\n",
    )
    .unwrap();
    let run = Cli::raw(&["run", path_str(&drugs), "--duration", "1"]).run();
    assert_bad_input(&run, "pharmacology.applications.1.start_s");
    assert_bad_input(&run, "drugs.toml:10");
    let scene = || Cli::raw(&["scene", SCENE]);
    assert_bad_input(
        &scene().set("pharmacology.ttx_nm=-5").run(),
        "pharmacology.ttx_nm",
    );
    assert_bad_input(
        &scene()
            .set("pharmacology.applications=[{drug = \"cnqx\", concentration = 10, start_s = -5}]")
            .run(),
        "pharmacology.applications.0.start_s",
    );
    assert_bad_input(
        &scene()
            .set("pharmacology.applications=[{drug = \"nbqx\", concentration = 10, start_s = 5}]")
            .run(),
        "nbqx",
    );
    // A valid schedule prints back with every key.
    let o = scene()
        .set("pharmacology.applications=[{drug = \"ttx\", concentration = 100, start_s = 5}]")
        .run();
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let printed = stdout(&o);
    assert!(
        printed.contains("[[pharmacology.applications]]") && printed.contains("wash_in_s = 0.0"),
        "{printed}"
    );
}

#[test]
fn array_file_loads_and_its_errors_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let layout = dir.path().join("layout.toml");
    std::fs::write(
        &layout,
        "[[electrode]]\nname = \"A\"\nx_um = -100.0\ny_um = 0.0\n\n[[electrode]]\nname = \"B\"\nx_um = 100.0\ny_um = 0.0\n",
    )
    .unwrap();
    let scene = dir.path().join("s.toml");
    std::fs::write(
        &scene,
        "[electrodes]\narray = \"file\"\nfile = \"layout.toml\"\nreference = \"\"\n",
    )
    .unwrap();
    let o = Cli::info(&scene).json().run();
    let v = json_of(&o);
    assert_eq!(v["electrodes"], 2);
    // Duplicate names, outside the dish, unknown reference.
    std::fs::write(
        &layout,
        "[[electrode]]\nname = \"A\"\nx_um = 0.0\ny_um = 0.0\n[[electrode]]\nname = \"A\"\nx_um = 1.0\ny_um = 0.0\n",
    )
    .unwrap();
    assert_bad_input(&Cli::info(&scene).run(), "twice");
    std::fs::write(
        &layout,
        "[[electrode]]\nname = \"A\"\nx_um = 9000.0\ny_um = 0.0\n",
    )
    .unwrap();
    assert_bad_input(&Cli::info(&scene).run(), "outside the dish");
    std::fs::write(
        &layout,
        "[[electrode]]\nname = \"A\"\nx_um = 0.0\ny_um = 0.0\n",
    )
    .unwrap();
    assert_bad_input(
        &Cli::info(&scene).set("electrodes.reference=Z").run(),
        "electrodes.reference",
    );
    // Pads and a reference the array lacks, written in the scene: the scene's file and line.
    let written = dir.path().join("w.toml");
    std::fs::write(
        &written,
        "[electrodes]\narray = \"file\"\nfile = \"layout.toml\"\nreference = \"\"\n\n\
         [[stimulus.epochs]]\nduration_s = 1.0\npads = [\"A\", \"Z\"]\n",
    )
    .unwrap();
    let o = Cli::info(&written).run();
    assert_bad_input(&o, "no electrode named `Z`");
    assert!(stderr(&o).contains("w.toml:8"), "{}", stderr(&o));
    std::fs::write(
        &written,
        "[electrodes]\narray = \"file\"\nfile = \"layout.toml\"\nreference = \"Q\"\n",
    )
    .unwrap();
    let o = Cli::info(&written).run();
    assert_bad_input(&o, "electrodes.reference");
    assert!(stderr(&o).contains("w.toml:4"), "{}", stderr(&o));
    std::fs::write(&layout, "[[electrode]]\nnom = \"A\"\n").unwrap();
    assert_bad_input(&Cli::info(&scene).run(), "layout.toml");
}

#[test]
fn closed_stdout_is_not_a_panic() {
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_culturesim"))
        .args(&Cli::raw(&["scene", SCENE]).args)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
}

// ------------------------------------------------------------------ hardening

/// Class 8: the largest seeds are refused with the range, never wrapped to −1; `info` of a file
/// that is neither a culture nor a scene names both readings; an empty file is no scene.
#[test]
fn seeds_and_unreadable_info_targets_say_what_is_wrong() {
    let o = Cli::info(SCENE).seed("18446744073709551615").run();
    assert_bad_input(&o, "9223372036854775807");
    assert!(!stderr(&o).contains("-1"), "{}", stderr(&o));
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("noise.bin");
    std::fs::write(&bin, [0xffu8, 0xfe, 0, 1, 2]).unwrap();
    let o = Cli::info(&bin).run();
    assert_bad_input(&o, "neither a culture file");
    assert!(stderr(&o).contains("nor a scene"), "{}", stderr(&o));
    let empty = dir.path().join("empty.toml");
    std::fs::write(&empty, "\n").unwrap();
    assert_bad_input(&Cli::info(&empty).run(), "is empty");
}

/// Class 6: `loop --set camera.fps=1e9` is refused at once (it used to never finish), and a
/// array file of 100 000 electrodes is refused by its count in linear time, one of 400 000 by its
/// size; one of 20 000 loads.
#[test]
fn huge_rates_and_arrays_finish_in_bounded_time() {
    let t = std::time::Instant::now();
    let o = Cli::raw(&["loop", SCENE, "--fast", "--duration", "1"])
        .set("camera.fps=1e9")
        .run();
    assert_bad_input(&o, "camera.fps");
    assert!(t.elapsed().as_secs_f64() < 60.0, "{:?}", t.elapsed());

    let dir = tempfile::tempdir().unwrap();
    let layout = dir.path().join("layout.toml");
    let scene = dir.path().join("s.toml");
    std::fs::write(
        &scene,
        "[electrodes]\narray = \"file\"\nfile = \"layout.toml\"\nreference = \"\"\n",
    )
    .unwrap();
    let write_layout = |n: usize| {
        let mut text = String::with_capacity(n * 48);
        for i in 0..n {
            text.push_str(&format!(
                "[[electrode]]\nname = \"e{i}\"\nx_um = {}.0\ny_um = {}.0\n",
                i % 1000,
                i / 1000 % 1000
            ));
        }
        std::fs::write(&layout, text).unwrap();
    };
    write_layout(100_000);
    let t = std::time::Instant::now();
    assert_bad_input(&Cli::info(&scene).run(), "65536 supported");
    assert!(t.elapsed().as_secs_f64() < 60.0, "{:?}", t.elapsed());
    // A array file larger than a text input may be is refused by its size.
    write_layout(400_000);
    assert_bad_input(
        &Cli::info(&scene).run(),
        "is larger than 16 MiB, the most culturesim reads from a array file",
    );
    write_layout(20_000);
    let t = std::time::Instant::now();
    let v = json_of(&Cli::info(&scene).set("dish.size_um=2500").json().run());
    assert_eq!(v["electrodes"], 20_000);
    assert!(t.elapsed().as_secs_f64() < 60.0, "{:?}", t.elapsed());
}

/// Class 7: an LVM cut mid-row (mid-number) is an error naming the line, in `replay`; NaN or
/// Inf cells in a replay are refused, naming the line and channel.
#[test]
fn truncated_and_non_finite_replays_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let lvm = dir.path().join("r.lvm");
    let o = Cli::raw(&["run", SCENE, "--duration", "0.02", "--engine", "cpu"])
        .flag("--lvm", path_str(&lvm))
        .flag("--summary", path_str(&dir.path().join("s.json")))
        .run();
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let text = std::fs::read_to_string(&lvm).unwrap();
    let lines = text.trim_end().lines().count();
    // Cut in the middle of the last row's last number.
    let cut = dir.path().join("cut.lvm");
    std::fs::write(&cut, &text[..text.trim_end().len() - 3]).unwrap();
    let o = Cli::raw(&["replay", path_str(&cut)]).run();
    assert_bad_input(&o, &format!("cut.lvm:{lines}"));
    assert!(stderr(&o).contains("truncated"), "{}", stderr(&o));
    // A NaN cell in row 5.
    let mut rows: Vec<String> = text.lines().map(String::from).collect();
    let first_row = lines - 20;
    let mut cells: Vec<String> = rows[first_row + 4].split('\t').map(String::from).collect();
    cells[3] = "NaN".into();
    rows[first_row + 4] = cells.join("\t");
    let nan = dir.path().join("nan.lvm");
    std::fs::write(&nan, rows.join("\r\n") + "\r\n").unwrap();
    let o = Cli::raw(&["replay", path_str(&nan)]).run();
    assert_bad_input(&o, &format!("nan.lvm:{}", first_row + 5));
}

//! The book's references against the code: the scene-key reference
//! (`docs/src/guide/scene-keys.md`) names every key the loader accepts, and no key it does not.

use std::collections::BTreeSet;

use culturesim::scene::validate::Keys;
use culturesim::scene::{Scene, parse_scene_text};

use crate::common::root;

/// Lists and optional tables that the built-in defaults leave empty, filled once each so that
/// their entries' keys are walked too.
const FILLED: &str = r#"
[plating]
adhesion = "clusters"

[plating.clusters]
radius_um = 100.0
spacing_um = 550.0
jitter_um = 0.0

[[pharmacology.applications]]
drug = "bicuculline"
concentration = 10.0
start_s = 1.0

[[stimulus.epochs]]
duration_s = 1.0
pads = "left"

[[control.templates]]
name = "left"
command = "left"
pads = "left"
value = 1.0

[training]
amplitude_mv = 30.0
probe = ["44"]

[[camera.distractors]]
azimuth_deg = 10.0
elevation_deg = 0.0
size_deg = 5.0
rgb = [0, 255, 0]
"#;

/// `stimulus.epochs.3.pads` → `stimulus.epochs.N.pads`, as the reference writes list entries.
fn generic(key: &str) -> String {
    key.split('.')
        .map(|s| {
            if s.chars().all(|c| c.is_ascii_digit()) {
                "N"
            } else {
                s
            }
        })
        .collect::<Vec<_>>()
        .join(".")
}

/// The keys of `scene` that hold values: every key no other key extends. Lists of numbers
/// (`camera.target_rgb.0`) are one key.
fn leaf_keys(scene: &Scene, into: &mut BTreeSet<String>) {
    let keys = Keys::of(scene);
    let all: BTreeSet<String> = keys.all().filter(|k| !k.is_empty()).map(generic).collect();
    for k in &all {
        if k.ends_with(".N") && !all.iter().any(|o| o.starts_with(&format!("{k}."))) {
            // An entry of a list of numbers or names: its list is the key.
            continue;
        }
        // A list of numbers or names (`camera.target_rgb`) is extended only by its entries:
        // it is a key itself.
        let entry = format!("{k}.N");
        let extended = all
            .iter()
            .any(|o| o.starts_with(&format!("{k}.")) && *o != entry);
        if !extended {
            into.insert(k.clone());
        }
    }
}

/// The keys in the reference's tables: the first column of each row, in backticks.
fn documented() -> BTreeSet<String> {
    let path = root().join("docs/src/guide/scene-keys.md");
    let text = std::fs::read_to_string(&path).expect("the scene-key reference");
    text.lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .filter_map(|l| l.split_once('`').map(|(k, _)| k.to_string()))
        .collect()
}

#[test]
fn every_scene_key_is_in_the_book_and_every_key_there_is_read() {
    let mut accepted = BTreeSet::new();
    let defaults = parse_scene_text("", "(built-in defaults)", &[], None).unwrap();
    leaf_keys(&defaults, &mut accepted);
    let filled = parse_scene_text(FILLED, "(filled)", &[], None).expect("the filled scene loads");
    leaf_keys(&filled, &mut accepted);
    for entry in std::fs::read_dir(root().join("scenes")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).unwrap();
            let scene = parse_scene_text(&text, &path.display().to_string(), &[], None)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            leaf_keys(&scene, &mut accepted);
        }
    }
    assert!(accepted.len() > 100, "too few keys walked: {accepted:?}");

    let documented = documented();
    let missing: Vec<_> = accepted.difference(&documented).collect();
    assert!(
        missing.is_empty(),
        "scene keys the loader accepts but docs/src/guide/scene-keys.md does not list: {missing:?}"
    );
    // Documented keys that no scene has: only the old names the loader still reads.
    let renamed = ["electrodes.layout"];
    let stale: Vec<_> = documented
        .iter()
        .filter(|k| !renamed.contains(&k.as_str()))
        .filter(|k| {
            !accepted.contains(*k) && !accepted.iter().any(|a| a.starts_with(&format!("{k}.")))
        })
        .collect();
    assert!(
        stale.is_empty(),
        "docs/src/guide/scene-keys.md lists keys no scene has: {stale:?}"
    );
}

//! Property-based fuzzing (proptest) of the parsers of untrusted input: the scene loader,
//! the culture-file reader, the LVM reader, the Manus CAN frame decoder and LSL stimulation
//! commands. Each target must
//! never panic, and every error must say where: the scene's file (and, for a bad value, its
//! dotted key, with its line where the file writes it), the culture file, the LVM text and its
//! line, the CAN id. The suite runs a few
//! thousand cases in all; `CULTURESIM_FUZZ_CASES=N` raises each target's count for a longer
//! run (README, Hardening).

use std::path::Path;

use culturesim::culture::file;
use culturesim::drivers::manus::protocol::{Frame, Ids, decode_arm, decode_pc};
use culturesim::io::lvm::{LvmWriteOptions, LvmWriter, parse_lvm};
use culturesim::scene::parse_scene_text;
use proptest::prelude::*;

/// Cases per target: `CULTURESIM_FUZZ_CASES`, else `default`.
fn cases(default: u32) -> ProptestConfig {
    let n = std::env::var("CULTURESIM_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default);
    ProptestConfig {
        cases: n,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Scene text made of real keys and values, so the fuzzer reaches validation, not only the
/// TOML parser.
fn scene_text() -> impl Strategy<Value = String> {
    let key = prop::sample::select(vec![
        "dish.size_um",
        "dish.site_um",
        "plating.density_per_mm2",
        "plating.survival",
        "growth.mean_out_degree",
        "growth.walk_max_steps",
        "synapses.conduction_velocity_um_per_ms",
        "camera.fps",
        "detector.window",
        "detector.sd",
        "stimulus.pulse_rate_hz",
        "run.seed",
        "electrodes.radius_um",
    ]);
    let value = prop::sample::select(vec![
        "0",
        "-1",
        "1e9",
        "1e300",
        "nan",
        "inf",
        "0.1",
        "30",
        "\"median\"",
        "\"x\"",
        "[]",
        "true",
        "18446744073709551615",
    ]);
    prop::collection::vec((key, value), 0..6).prop_map(|kv| {
        kv.iter()
            .map(|(k, v)| {
                let (table, key) = k.split_once('.').unwrap_or(("run", k));
                format!("[{table}]\n{key} = {v}\n")
            })
            .collect()
    })
}

fn small_culture_bytes() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.culture");
    let mut scene = culturesim::scene::Scene::default();
    scene.plating.density_per_mm2 = 20.0;
    let built =
        culturesim::culture::build(&culturesim::scene::LoadedScene::from_scene(scene)).unwrap();
    file::save(&built.culture, &p).unwrap();
    std::fs::read(&p).unwrap()
}

fn small_lvm() -> String {
    let names: Vec<String> = ["12", "13", "14"].map(String::from).to_vec();
    let mut w = LvmWriter::new(Vec::new(), &names, 0.001, 20, &LvmWriteOptions::default()).unwrap();
    for k in 0..20 {
        w.write_row(&[k as f64 * 1e-6, -1e-5, 0.5]).unwrap();
    }
    String::from_utf8(w.finish().unwrap()).unwrap()
}

proptest! {
    #![proptest_config(cases(1000))]

    #[test]
    fn scene_loader_never_panics(text in scene_text(), noise in ".{0,40}") {
        for t in [text.clone(), format!("{text}{noise}")] {
            if let Err(e) = parse_scene_text(&t, "fuzz.toml", &[], None) {
                let m = e.to_string();
                prop_assert!(m.contains("fuzz.toml"), "names no file: {m}");
                if let culturesim::scene::SceneError::Invalid { errors, .. } = &e {
                    prop_assert!(!errors.is_empty());
                    for inv in errors {
                        // A dotted key of the scene, in the message; its line where the file
                        // writes it.
                        let key = &inv.invalid.key;
                        prop_assert!(key.contains('.') && m.contains(key.as_str()), "{m}");
                        let table = key.split('.').next().unwrap_or("");
                        let written = t.contains(&format!("[{table}]"))
                            && t.contains(&format!("{} =", key.rsplit('.').next().unwrap_or("")));
                        if written {
                            prop_assert!(
                                inv.origin.as_deref().is_some_and(|o| o.starts_with("fuzz.toml:")),
                                "{key} is written in the file but its line is not named: {m}"
                            );
                        }
                    }
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(cases(500))]

    #[test]
    fn culture_reader_never_panics(
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        rechecksum in any::<bool>(),
        cut in any::<Option<prop::sample::Index>>(),
    ) {
        thread_local!(static GOOD: Vec<u8> = small_culture_bytes());
        let mut bytes = GOOD.with(Clone::clone);
        for (at, b) in &edits {
            let i = at.index(bytes.len());
            bytes[i] = *b;
        }
        if let Some(c) = cut {
            bytes.truncate(c.index(bytes.len()));
        }
        // Re-checksummed, the damage reaches the field checks behind the CRC.
        if rechecksum && bytes.len() >= 28 {
            let end = bytes.len() - 4;
            let crc = crc32fast::hash(&bytes[..end]);
            bytes[end..].copy_from_slice(&crc.to_le_bytes());
        }
        if let Err(e) = file::parse(&bytes, Path::new("fuzz.culture")) {
            prop_assert!(e.to_string().contains("fuzz.culture"));
        }
    }

    #[test]
    fn lvm_reader_never_panics(
        edits in prop::collection::vec((any::<prop::sample::Index>(), prop::sample::select(
            vec![b'\t', b'\n', b'\r', b',', b'.', b'-', b'e', b'9', b'N', b' ', 0u8, 0xff]
        )), 0..6),
        cut in any::<prop::sample::Index>(),
    ) {
        thread_local!(static GOOD: String = small_lvm());
        let mut bytes = GOOD.with(|g| g.clone().into_bytes());
        for (at, b) in &edits {
            let i = at.index(bytes.len());
            bytes[i] = *b;
        }
        bytes.truncate(cut.index(bytes.len() + 1));
        let text = String::from_utf8_lossy(&bytes);
        if let Err(e) = parse_lvm(&text) {
            // The text's name and, for a parse error, its line.
            let m = e.to_string();
            prop_assert!(m.starts_with("<text>"), "{m}");
            if let culturesim::io::lvm::LvmError::Parse { line, .. } = &e {
                prop_assert!(*line >= 1 && m.starts_with(&format!("<text>:{line}: ")), "{m}");
            }
        }
    }
}

proptest! {
    #![proptest_config(cases(2000))]

    #[test]
    fn can_decoder_never_panics(
        id in 0u32..0x800,
        data in prop::collection::vec(any::<u8>(), 0..=8),
    ) {
        let ids = Ids::default();
        let f = Frame::new(id, &data).unwrap();
        // The frame's CAN id, as the message writes it.
        for e in [decode_arm(&f, &ids).err(), decode_pc(&f, &ids).err()].into_iter().flatten() {
            let m = e.to_string();
            prop_assert!(m.contains("CAN id") && m.contains(&format!("{id:#x}").trim_start_matches("0x").to_string()), "{m}");
        }
    }
}

/// Stimulation command text made of the real keys with values of every kind, and raw noise.
fn stim_command() -> impl Strategy<Value = String> {
    let value = prop_oneof![
        Just("null".to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        Just("1e400".to_string()),
        Just("\"left\"".to_string()),
        Just("\"44\"".to_string()),
        Just("[\"44\", \"12\"]".to_string()),
        Just("[\"99\"]".to_string()),
        prop::collection::vec(-2000.0f64..2000.0, 0..5).prop_map(|v| format!("{v:?}")),
        ".{0,8}".prop_map(|s| serde_json::to_string(&s).unwrap()),
    ];
    let key = prop_oneof![
        Just("electrodes"),
        Just("amplitude_mv"),
        Just("width_ms"),
        Just("waveform_mv"),
        Just("at_ms"),
        Just("id"),
        Just("volts"),
    ];
    prop_oneof![
        prop::collection::vec((key, value), 0..6).prop_map(|kv| {
            let body: Vec<String> = kv.iter().map(|(k, v)| format!("\"{k}\": {v}")).collect();
            format!("{{{}}}", body.join(", "))
        }),
        ".{0,60}",
    ]
}

/// The default scene's array and pulse.
fn stim_rules() -> &'static culturesim::io::lsl::stim::Rules {
    static RULES: std::sync::OnceLock<culturesim::io::lsl::stim::Rules> =
        std::sync::OnceLock::new();
    RULES.get_or_init(|| {
        let path = crate::common::root().join("scenes/paper_left_right.toml");
        let loaded = culturesim::scene::load_scene(Some(&path), &[], None).unwrap();
        culturesim::io::lsl::stim::Rules {
            array: culturesim::culture::array_for(&loaded).unwrap(),
            default_amplitude_mv: 30.0,
            default_width_ms: 1,
        }
    })
}

proptest! {
    #![proptest_config(cases(2000))]

    /// An LSL stimulation command never panics; accepted, it is a pulse the dish can take,
    /// refused, it says why.
    #[test]
    fn stimulation_commands_never_panic(text in stim_command(), next in 0u64..1_000_000) {
        match stim_rules().parse(&text, next, 1.0) {
            Ok(p) => {
                prop_assert!(!p.pads.is_empty() && p.pads.iter().all(|&i| i < 60));
                prop_assert!(!p.waveform.is_empty() && p.waveform.len() <= 10_000);
                prop_assert!(p.waveform.iter().all(|a| a.is_finite() && a.abs() <= 1000.0));
                prop_assert!(p.start >= next);
            }
            Err((_, reason)) => prop_assert!(!reason.is_empty()),
        }
    }
}

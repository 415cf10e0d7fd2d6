//! The culture file: round trip, byte-identical rebuilds, seed sensitivity, and every kind of bad
//! file (truncated, corrupted, newer version, not a culture) as a clear error, never a panic.

use std::path::Path;

use culturesim::culture::file::{self, CultureFileError};

use crate::common::*;

fn built_bytes(dir: &Path, name: &str, extra: &[&str]) -> Vec<u8> {
    let out = dir.join(name);
    let mut args = vec![
        "build",
        "scenes/paper_left_right.toml",
        "-o",
        path_str(&out),
    ];
    args.extend_from_slice(extra);
    let o = culturesim(&args);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    std::fs::read(&out).unwrap()
}

#[test]
fn save_and_load_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let built = build(scene_with(&["synapses.weight_jitter=0.2"]));
    let path = dir.path().join("c.culture");
    file::save(&built.culture, &path).unwrap();
    let back = file::load(&path).unwrap();
    assert_eq!(back, built.culture);
    assert!(file::looks_like_culture(&path));
    // The scene inside is the full scene it was built from.
    let scene = culturesim::scene::parse_scene_text(&back.scene_toml, "stored", &[], None).unwrap();
    assert_eq!(scene.synapses.weight_jitter, 0.2);
    // The bytes in memory are the file's, and read back the same.
    let bytes = file::to_bytes(&built.culture).unwrap();
    assert_eq!(bytes, std::fs::read(&path).unwrap());
    assert_eq!(file::parse(&bytes, &path).unwrap(), built.culture);
}

#[test]
fn same_seed_same_bytes_other_seed_other_culture() {
    let dir = tempfile::tempdir().unwrap();
    let a = built_bytes(dir.path(), "a.culture", &["--seed", "11"]);
    let b = built_bytes(dir.path(), "b.culture", &["--seed", "11"]);
    let c = built_bytes(dir.path(), "c.culture", &["--seed", "12"]);
    assert!(a == b, "same scene and seed gave different files");
    assert_ne!(a, c);
    let ca = file::parse(&a, Path::new("a")).unwrap();
    let cc = file::parse(&c, Path::new("c")).unwrap();
    assert_ne!(ca.cells.pos_um, cc.cells.pos_um);
    assert_ne!(ca.synapses.target, cc.synapses.target);
    // Random walk is deterministic too.
    let w1 = built_bytes(
        dir.path(),
        "w1.culture",
        &["--set", "growth.model=random_walk"],
    );
    let w2 = built_bytes(
        dir.path(),
        "w2.culture",
        &["--set", "growth.model=random_walk"],
    );
    assert!(w1 == w2);
}

fn small_culture_bytes() -> Vec<u8> {
    let built = build(scene_with(&["plating.density_per_mm2=200"]));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.culture");
    file::save(&built.culture, &path).unwrap();
    std::fs::read(&path).unwrap()
}

#[test]
fn truncated_files_are_errors() {
    let bytes = small_culture_bytes();
    for len in [0, 5, 8, 20, 24, 100, bytes.len() / 2, bytes.len() - 1] {
        let e = file::parse(&bytes[..len], Path::new("t.culture")).unwrap_err();
        match (len, &e) {
            (0..=7, CultureFileError::NotACulture { .. }) => {}
            (8.., CultureFileError::Truncated { .. }) => {}
            _ => panic!("length {len}: unexpected error {e}"),
        }
        assert!(e.to_string().contains("t.culture"));
    }
}

#[test]
fn every_corrupted_byte_is_caught() {
    let bytes = small_culture_bytes();
    // Flip one byte at many places: always an error, never a panic.
    let step = (bytes.len() / 300).max(1);
    for pos in (0..bytes.len()).step_by(step) {
        let mut b = bytes.clone();
        b[pos] ^= 0x5a;
        let r = file::parse(&b, Path::new("x"));
        assert!(r.is_err(), "flipping byte {pos} went unnoticed");
    }
    let mut b = bytes.clone();
    let mid = b.len() / 2;
    b[mid] ^= 1;
    assert!(matches!(
        file::parse(&b, Path::new("x")),
        Err(CultureFileError::Checksum { .. })
    ));
}

/// Recompute the trailing checksum, so a test can reach the structural checks behind it.
fn reseal(mut b: Vec<u8>) -> Vec<u8> {
    let n = b.len() - 4;
    let crc = crc32fast::hash(&b[..n]);
    b[n..].copy_from_slice(&crc.to_le_bytes());
    b
}

#[test]
fn structurally_bad_files_with_valid_checksums_are_errors() {
    let bytes = small_culture_bytes();
    // Garbage in the payload (right after the header: the seed is any u64, so start later).
    for pos in [
        40usize,
        44,
        60,
        bytes.len() / 3,
        bytes.len() - 12,
        bytes.len() - 6,
    ] {
        let mut b = bytes.clone();
        for k in 0..4 {
            b[pos + k] = 0xff;
        }
        // Whatever it hits, parsing must not panic; most hits are errors.
        let _ = file::parse(&reseal(b), Path::new("x"));
    }
    // A payload length that lies.
    let mut b = bytes.clone();
    b[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
    assert!(file::parse(&reseal(b), Path::new("x")).is_err());
    // A target outside the culture (the last synapse's target sits before the weights).
    let c = file::parse(&bytes, Path::new("x")).unwrap();
    let m = c.synapses.synapses();
    let target_end = bytes.len() - 4 - m * 6;
    let mut b = bytes.clone();
    b[target_end - 4..target_end].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = file::parse(&reseal(b), Path::new("x"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("targets neuron"), "{e}");
    // A zero delay.
    let mut b = bytes.clone();
    let last_delay = bytes.len() - 4 - 2;
    b[last_delay..last_delay + 2].copy_from_slice(&0u16.to_le_bytes());
    let e = file::parse(&reseal(b), Path::new("x"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("zero delay"), "{e}");
}

#[test]
fn newer_version_is_a_clear_error() {
    let mut b = small_culture_bytes();
    b[8..12].copy_from_slice(&(file::VERSION + 1).to_le_bytes());
    let e = file::parse(&b, Path::new("new.culture")).unwrap_err();
    assert!(
        matches!(e, CultureFileError::NewerVersion { found, .. } if found == file::VERSION + 1)
    );
    assert!(e.to_string().contains("newer"), "{e}");
}

#[test]
fn cli_reports_bad_culture_files_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = small_culture_bytes();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "trunc.culture",
            bytes[..bytes.len() / 2].to_vec(),
            "truncated",
        ),
        (
            "flip.culture",
            {
                let mut b = bytes.clone();
                let i = b.len() / 2;
                b[i] ^= 0x10;
                b
            },
            "checksum",
        ),
        (
            "new.culture",
            {
                let mut b = bytes.clone();
                b[8] = 9;
                b
            },
            "newer",
        ),
    ];
    for (name, content, needle) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, content).unwrap();
        let o = culturesim(&["info", path_str(&p)]);
        assert_bad_input(&o, needle);
        assert_bad_input(&o, name);
    }
    // Not a culture and not a scene either.
    let p = dir.path().join("noise.bin");
    std::fs::write(&p, [0u8, 159, 146, 150, 1, 2, 3]).unwrap();
    let o = culturesim(&["info", path_str(&p)]);
    assert_eq!(code(&o), 2);
    assert!(!stderr(&o).contains("panicked"));
}

#[test]
fn failed_write_keeps_the_old_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("keep.culture");
    let first = built_bytes(dir.path(), "keep.culture", &[]);
    // A failing build (bad scene) must not touch the existing file.
    let o = culturesim(&[
        "build",
        "scenes/paper_left_right.toml",
        "-o",
        path_str(&out),
        "--set",
        "plating.survival=7",
    ]);
    assert_bad_input(&o, "plating.survival");
    assert_eq!(std::fs::read(&out).unwrap(), first);
    // No temporary files left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
}

// ------------------------------------------------------------------ hardening

/// A small, valid culture made by hand: 2 cells, 1 synapse, 2 pads on a 100 µm dish.
fn tiny_culture() -> culturesim::culture::Culture {
    use culturesim::culture::{CellKind, Cells, Csr, Culture, Electrode, ElectrodeArray};
    use glam::Vec2;
    Culture {
        seed: 1,
        scene_toml: String::new(),
        dish_um: 100.0,
        site_um: 10.0,
        cells_plated: 3,
        cells: Cells {
            pos_um: vec![Vec2::new(5.0, 5.0), Vec2::new(50.0, 50.0)],
            kind: vec![CellKind::Excitatory, CellKind::Inhibitory],
        },
        synapses: Csr {
            row_ptr: vec![0, 1, 1],
            target: vec![1],
            weight: vec![0.5],
            delay_ms: vec![2],
        },
        array: ElectrodeArray {
            electrodes: vec![
                Electrode {
                    name: "a".into(),
                    pos_um: Vec2::new(20.0, 20.0),
                    diameter_um: 30.0,
                },
                Electrode {
                    name: "b".into(),
                    pos_um: Vec2::new(80.0, 80.0),
                    diameter_um: 30.0,
                },
            ],
            radius_um: 50.0,
            reference: None,
        },
    }
}

/// Class 1: checksum-valid files (written by the crate's own writer, which re-checksums) whose
/// contents `build` could not have written are refused on load, naming the field; `info` of one
/// is exit 2, not a panic or an abort.
#[test]
fn checksum_valid_impossible_cultures_are_refused() {
    type Edit = fn(&mut culturesim::culture::Culture);
    let cases: [(&str, Edit, &str); 14] = [
        (
            "far cell",
            |c| c.cells.pos_um[1].x = 3.0e9,
            "cell 1 position",
        ),
        (
            "negative cell",
            |c| c.cells.pos_um[0].y = -1.0,
            "cell 0 position",
        ),
        ("negative dish", |c| c.dish_um = -100.0, "dish_um"),
        ("zero dish", |c| c.dish_um = 0.0, "dish_um"),
        ("zero site", |c| c.site_um = 0.0, "site_um"),
        ("tiny site", |c| c.site_um = 1e-6, "site_um"),
        ("zero radius", |c| c.array.radius_um = 0.0, "radius_um"),
        (
            "absurd plated",
            |c| c.cells_plated = u64::MAX,
            "cells_plated",
        ),
        (
            "empty name",
            |c| c.array.electrodes[0].name.clear(),
            "electrode 0 name",
        ),
        (
            "duplicate name",
            |c| c.array.electrodes[1].name = "a".into(),
            "appears twice",
        ),
        (
            "non-ASCII name",
            |c| c.array.electrodes[0].name = "é".into(),
            "electrode 0 name",
        ),
        (
            "tab in name",
            |c| c.array.electrodes[1].name = "x\ty".into(),
            "electrode 1 name",
        ),
        (
            "pad off the dish",
            |c| c.array.electrodes[1].pos_um.x = 1e6,
            "electrode 1",
        ),
        (
            "delay too long",
            |c| c.synapses.delay_ms[0] = 65_535,
            "delay_ms[0]",
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.culture");
    file::save(&tiny_culture(), &good).unwrap();
    assert_eq!(file::load(&good).unwrap(), tiny_culture());
    for (what, edit, needle) in cases {
        let mut c = tiny_culture();
        edit(&mut c);
        let p = dir
            .path()
            .join(format!("{}.culture", what.replace(' ', "_")));
        file::save(&c, &p).unwrap();
        match file::load(&p) {
            Err(e @ CultureFileError::Impossible { .. }) => {
                let m = e.to_string();
                assert!(m.contains(needle), "{what}: {m}");
                assert!(m.contains(path_str(&p)), "{what}: {m}");
            }
            other => panic!("{what}: {other:?}"),
        }
    }
    // Through the binary: the far cell used to panic `info` (index out of bounds) or abort it.
    let mut far = tiny_culture();
    far.cells.pos_um[1].x = 3.0e9;
    let p = dir.path().join("far.culture");
    file::save(&far, &p).unwrap();
    assert_bad_input(
        &culturesim(&["info", path_str(&p)]),
        "outside the 100 µm dish",
    );
    let o = culturesim(&[
        "run",
        "scenes/paper_left_right.toml",
        "--culture",
        path_str(&p),
        "--duration",
        "0.01",
    ]);
    assert_bad_input(&o, "cell 1 position");
}

/// Class 1: unknown flag bits (the header edited and the checksum recomputed) are refused.
#[test]
fn unknown_flag_bits_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("flags.culture");
    file::save(&tiny_culture(), &p).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    bytes[12] = 0x04;
    let end = bytes.len() - 4;
    let crc = crc32fast::hash(&bytes[..end]);
    bytes[end..].copy_from_slice(&crc.to_le_bytes());
    let e = file::parse(&bytes, &p).unwrap_err();
    assert!(
        matches!(e, CultureFileError::UnknownFlags { flags: 4, .. }),
        "{e}"
    );
}

/// Class 3: nothing is renamed into place until every output is made: a map that cannot be
/// written leaves the existing culture file as it was, and no temporary file behind.
#[test]
fn a_failed_map_keeps_the_old_culture_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("keep.culture");
    let first = built_bytes(dir.path(), "keep.culture", &[]);
    let seed2 = ["--seed", "2"];
    // Unknown map format: refused before the work.
    let bad_ext = dir.path().join("map.gif");
    let mut args = vec![
        "build",
        "scenes/paper_left_right.toml",
        "-o",
        path_str(&out),
    ];
    args.extend_from_slice(&seed2);
    let mut a = args.clone();
    a.extend_from_slice(&["--map", path_str(&bad_ext)]);
    assert_bad_input(&culturesim(&a), "map.gif");
    assert_eq!(std::fs::read(&out).unwrap(), first);
    // A map in a folder that does not exist: fails after the culture is made.
    let no_dir = dir.path().join("missing/map.png");
    let mut a = args.clone();
    a.extend_from_slice(&["--map", path_str(&no_dir)]);
    assert_eq!(code(&culturesim(&a)), 2);
    assert_eq!(std::fs::read(&out).unwrap(), first);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
}

/// Class 4: an output that is a symbolic link keeps being a link (the file it points to is
/// replaced), and one that is a FIFO (a special file, like `/dev/null`) is written through, not
/// replaced by a regular file. Made in a temporary folder; `/dev` is never touched.
#[test]
fn special_files_and_links_are_written_through() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let real = dir.path().join("real.culture");
    let link = dir.path().join("link.culture");
    std::fs::write(&real, b"old").unwrap();
    std::os::unix::fs::symlink(&real, &link).unwrap();
    file::save(&tiny_culture(), &link).unwrap();
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert_eq!(file::load(&real).unwrap(), tiny_culture());

    let fifo = dir.path().join("fifo.culture");
    let reader = fifo_with_reader(&fifo);
    file::save(&tiny_culture(), &fifo).unwrap();
    let bytes = reader.join().unwrap();
    assert_eq!(file::parse(&bytes, &fifo).unwrap(), tiny_culture());
    let meta = std::fs::symlink_metadata(&fifo).unwrap();
    assert!(
        meta.file_type().is_fifo(),
        "the FIFO was replaced: {meta:?}"
    );
    // Nothing was left beside it.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 3, "{names:?}");
}

/// `run --lvm` into a FIFO (a reader on the other end, as a live consumer would be): the LVM
/// arrives whole through it, it reads back with the run's step count, and the FIFO is still a
/// FIFO afterwards.
#[test]
fn run_streams_its_lvm_through_a_fifo() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("live.lvm");
    let reader = fifo_with_reader(&fifo);
    let o = culturesim(&[
        "run",
        "scenes/paper_left_right.toml",
        "--engine",
        "cpu",
        "--duration",
        "0.5",
        "--lvm",
        path_str(&fifo),
    ]);
    if o.status.code() != Some(0) {
        // Release the reader (it waits for a writer) before failing.
        drop(std::fs::OpenOptions::new().write(true).open(&fifo));
        panic!("run failed: {}", stderr(&o));
    }
    let bytes = reader.join().unwrap();
    let copy = dir.path().join("copy.lvm");
    std::fs::write(&copy, &bytes).unwrap();
    let data = culturesim::io::lvm::read_lvm(&copy).expect("the streamed LVM reads back");
    assert_eq!(data.samples(), 500);
    assert_eq!(json_of(&o)["steps"], 500);
    assert!(
        std::fs::symlink_metadata(&fifo)
            .unwrap()
            .file_type()
            .is_fifo(),
        "the FIFO was replaced"
    );
}

/// Make a FIFO at `path` and a thread that reads it to the end.
fn fifo_with_reader(path: &std::path::Path) -> std::thread::JoinHandle<Vec<u8>> {
    let made = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .unwrap();
    assert!(made.success());
    let fifo = path.to_path_buf();
    std::thread::spawn(move || std::fs::read(&fifo).unwrap())
}

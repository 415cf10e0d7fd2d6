//! Lab Streaming Layer from Rust: the binding layer over a real liblsl (an outlet and an
//! inlet in this process, on loopback), the scene's `[lsl]` keys, and the command line's
//! refusals. The streams' behaviour against another LSL program is tested from Python with
//! pylsl as the peer (python/tests/test_lsl.py).
//!
//! liblsl is found as the binary finds it (`CULTURESIM_LIBLSL`, `PYLSL_LIB`, the system's
//! path); `scripts/test.sh` points `CULTURESIM_LIBLSL` at pylsl's. Where none is found the
//! library tests say so and pass, unless `CULTURESIM_REQUIRE_LSL` is set (by `scripts/test.sh`
//! whenever it found one, so CI cannot skip them).

use std::process::Command;

use culturesim::io::lsl::{self, Format, Inlet, LslError, Outlet, StreamInfo};

use crate::common::{assert_bad_input, root, scene_with};

fn have_liblsl() -> bool {
    match lsl::available() {
        Ok(_) => true,
        Err(e) => {
            assert!(
                std::env::var_os("CULTURESIM_REQUIRE_LSL").is_none(),
                "CULTURESIM_REQUIRE_LSL is set but liblsl does not load: {e}"
            );
            eprintln!("no liblsl here ({e}): the LSL library tests do not run");
            false
        }
    }
}

fn unique(prefix: &str) -> String {
    format!(
        "{prefix}-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    )
}

#[test]
fn a_signal_round_trips_with_its_description() {
    if !have_liblsl() {
        return;
    }
    let name = unique("rs-signal");
    let mut info = StreamInfo::new(&name, "EEG", 3, 1000.0, Format::Float32, "rs-src").unwrap();
    {
        let channels = info.desc().append("channels").unwrap();
        for label in ["12", "13", "14"] {
            channels
                .append("channel")
                .unwrap()
                .value("label", label)
                .unwrap()
                .value("unit", "microvolts")
                .unwrap();
        }
    }
    let outlet = Outlet::new(&info, 0, 10).unwrap();
    let found = lsl::resolve(&name, 10.0).unwrap();
    assert_eq!(
        (
            found.channels(),
            found.rate_hz(),
            found.format(),
            found.kind()
        ),
        (3, 1000.0, Format::Float32, "EEG".to_string())
    );
    let inlet = Inlet::open(&found, 10, 10.0, false).unwrap();
    let mut full = inlet.info(10.0).unwrap();
    assert_eq!(
        full.channel_labels(),
        ["12", "13", "14"].map(|l| (l.to_string(), "microvolts".to_string()))
    );
    assert!(outlet.wait_for_consumers(10.0));
    let t0 = lsl::local_clock().unwrap();
    let data: Vec<f32> = (0..300).map(|k| k as f32 * 0.5).collect();
    let stamps: Vec<f64> = (0..100).map(|k| t0 + k as f64 / 1000.0).collect();
    outlet.push_chunk(&data, &stamps).unwrap();
    // A chunk that is not whole samples is refused, not sent.
    assert!(matches!(
        outlet.push_chunk(&data[..7], &stamps[..2]),
        Err(LslError::Unfit { .. })
    ));
    let (mut got, mut got_t) = (Vec::new(), Vec::new());
    let (mut buf, mut ts) = (vec![0f32; 3 * 64], vec![0f64; 64]);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while got_t.len() < 100 && std::time::Instant::now() < deadline {
        let n = match inlet.pull_chunk(&mut buf, &mut ts).unwrap() {
            0 => match inlet.pull_sample(&mut buf[..3], 0.1).unwrap() {
                Some(t) => {
                    ts[0] = t;
                    1
                }
                None => 0,
            },
            n => n,
        };
        got.extend_from_slice(&buf[..3 * n]);
        got_t.extend_from_slice(&ts[..n]);
    }
    assert_eq!(got, data);
    assert_eq!(got_t, stamps);
}

#[test]
fn markers_round_trip_and_a_missing_stream_is_named() {
    if !have_liblsl() {
        return;
    }
    let name = unique("rs-markers");
    let info = StreamInfo::new(&name, "Markers", 1, 0.0, Format::String, "rs-m").unwrap();
    let outlet = Outlet::new(&info, 0, 10).unwrap();
    let inlet = Inlet::open(&lsl::resolve(&name, 10.0).unwrap(), 10, 10.0, false).unwrap();
    assert!(outlet.wait_for_consumers(10.0));
    outlet
        .push_str(r#"{"event": "test", "µ": 1}"#, 12.5)
        .unwrap();
    let got = inlet.pull_str(10.0).unwrap();
    assert_eq!(
        got,
        Some((r#"{"event": "test", "µ": 1}"#.to_string(), 12.5))
    );
    assert_eq!(inlet.pull_str(0.0).unwrap(), None);
    // A NUL byte cannot cross the C API: refused with the stream's name.
    let e = outlet.push_str("a\0b", 1.0).unwrap_err();
    assert!(e.to_string().contains(&name), "{e}");
    let missing = unique("rs-none");
    let e = lsl::resolve(&missing, 0.2).unwrap_err().to_string();
    assert!(
        e.contains(&missing) && e.contains("no stream of that name"),
        "{e}"
    );
}

#[test]
fn lsl_keys_are_validated() {
    let s = scene_with(&["lsl.chunk_ms=5", "lsl.signal_rate_hz=1000"]);
    assert_eq!((s.lsl.chunk_ms, s.lsl.signal_rate_hz), (5, 1000.0));
    for (set, key) in [
        ("lsl.signal_rate_hz=300", "lsl.signal_rate_hz"),
        ("lsl.signal_rate_hz=-1", "lsl.signal_rate_hz"),
        ("lsl.chunk_ms=0", "lsl.chunk_ms"),
        ("lsl.buffer_s=0", "lsl.buffer_s"),
        ("lsl.timeout_s=0", "lsl.timeout_s"),
        ("lsl.wait_for_consumer_s=-2", "lsl.wait_for_consumer_s"),
    ] {
        let o = crate::common::culturesim(&["scene", "--set", set]);
        assert_bad_input(&o, key);
    }
    // The extracellular readout's 25 kHz has more divisors.
    let o = crate::common::culturesim(&[
        "scene",
        "scenes/mea_extracellular.toml",
        "--set",
        "lsl.signal_rate_hz=5000",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", crate::common::stderr(&o));
}

#[test]
fn without_liblsl_the_lsl_flags_fail_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("s.json");
    let missing = dir.path().join("no-liblsl.so");
    for args in [
        vec!["run", "scenes/paper_left_right.toml", "--lsl", "x"],
        vec!["loop", "scenes/paper_left_right.toml", "--lsl-stim", "x"],
        vec!["loop", "scenes/paper_left_right.toml", "--source", "lsl:x"],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_culturesim"))
            .args(&args)
            .args(["--summary", summary.to_str().unwrap()])
            .env("CULTURESIM_LIBLSL", &missing)
            .current_dir(root())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("needs liblsl") && err.contains("no-liblsl.so"),
            "{args:?}: {err}"
        );
        assert!(!summary.exists(), "nothing is written");
    }
    let o =
        crate::common::culturesim(&["loop", "scenes/paper_left_right.toml", "--source", "dish"]);
    assert_bad_input(&o, "--source dish");
}

//! Bad input, part two, with real processes: two writers of one output (the second is refused,
//! the first ends with its own complete file), one file under two spellings (refused before
//! any work, whatever the spelling: `./`, absolute, through a linked folder), a dangling link
//! (refused before the run), endless inputs (`/dev/zero`, `/dev/urandom`, an endless pipe:
//! refused within a time bound, naming the file and the bound), flags that used to be
//! overridden quietly (`sweep --point A,B` on the CPU, `run --culture F --seed N`), a timed-out
//! sweep point (nothing hidden left behind), two sweeps of one file into one `out` at once
//! (every point's files as a sequential run's), and the messages that did not say what was
//! wrong (each now names its key, file or line).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common::*;

/// The paper's uniform scene, short, on the CPU.
const SCENE: &str = "scenes/paper_uniform.toml";

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_culturesim"));
    c.current_dir(root());
    c
}

/// Run in `dir` (relative paths are relative to it).
fn culturesim_in(dir: &Path, args: &[&str]) -> Output {
    bin()
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run culturesim")
}

/// `run` of the uniform scene for 1 s in `dir`, with `args`.
fn run_in(dir: &Path, args: &[&str]) -> Output {
    let scene = scene_abs();
    let mut all = vec!["run", scene.as_str(), "--duration", "1"];
    all.extend_from_slice(args);
    culturesim_in(dir, &all)
}

fn scene_abs() -> String {
    root().join(SCENE).display().to_string()
}

/// Hidden files (temporaries, spools, locks) under `dir`, recursively.
fn hidden_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(hidden_files(&p));
        } else if e.file_name().to_string_lossy().starts_with('.') {
            out.push(p);
        }
    }
    out
}

/// The summary keys that depend on the machine's speed, not on the simulation.
const TIMING_KEYS: [&str; 4] = [
    "wall_seconds",
    "realtime_factor",
    "build_seconds",
    "realtime",
];

fn without_timing(mut v: serde_json::Value) -> serde_json::Value {
    if let Some(o) = v.as_object_mut() {
        for k in TIMING_KEYS {
            o.remove(k);
        }
        o.remove("lvm");
    }
    v
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{p:?}: {e}")))
        .unwrap_or_else(|e| panic!("{p:?}: {e}"))
}

#[test]
fn a_second_writer_of_an_output_is_refused_and_the_first_keeps_its_own_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = std::fs::canonicalize(dir.path()).unwrap();
    std::fs::create_dir(d.join("real")).unwrap();
    std::os::unix::fs::symlink(d.join("real"), d.join("linked")).unwrap();
    let lvm = d.join("real/x.lvm");
    let summary = d.join("a.json");
    let first = bin()
        .args(["run", SCENE, "--engine", "cpu", "--duration", "100000"])
        .args(["--seed", "3", "--lvm", path_str(&lvm), "--summary"])
        .arg(&summary)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !spooling(first.id()) {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "the first run never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // The same LVM, however spelled, from another folder, and its stimulation record.
    for (cwd, spelled) in [
        (d.join("real"), "x.lvm"),
        (d.join("real"), "./x.lvm"),
        (d.clone(), "linked/x.lvm"),
        (PathBuf::from("/"), path_str(&lvm)),
    ] {
        let o = run_in(&cwd, &["--lvm", spelled]);
        assert_bad_input(&o, "another culturesim process");
        assert!(
            stderr(&o).contains(&format!("pid {}", first.id())),
            "{}",
            stderr(&o)
        );
    }
    let o = run_in(&d, &["--summary", "real/x.stimulation.csv"]);
    assert_bad_input(&o, "another culturesim process");
    Command::new("kill")
        .args(["-INT", &first.id().to_string()])
        .status()
        .unwrap();
    let out = first.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The first run's own, complete file: its sample count, its seed in the header.
    let s = read_json(&summary);
    let data = culturesim::io::lvm::read_lvm(&lvm).unwrap();
    assert_eq!(data.samples() as u64, s["steps"].as_u64().unwrap());
    assert!(std::fs::read_to_string(&lvm).unwrap().contains("seed 3"));
    assert!(hidden_files(&d).is_empty(), "{:?}", hidden_files(&d));
    // Released: a later run may write it.
    let o = culturesim_in(
        &d,
        &[
            "run",
            &scene_abs(),
            "--duration",
            "0.2",
            "--lvm",
            "linked/x.lvm",
        ],
    );
    assert_eq!(code(&o), 0, "{}", stderr(&o));
}

#[test]
fn one_file_under_two_spellings_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = std::fs::canonicalize(dir.path()).unwrap();
    std::fs::create_dir(d.join("sub")).unwrap();
    std::os::unix::fs::symlink(d.join("sub"), d.join("link")).unwrap();
    let abs = d.join("sub/x.csv").display().to_string();
    for (a, b) in [
        ("./sub/x.csv", "sub/x.csv"),
        ("sub/x.csv", abs.as_str()),
        ("link/x.csv", "sub/./x.csv"),
        ("link/../sub/x.csv", "sub/x.csv"),
    ] {
        for (fa, fb) in [("--spikes", "--summary"), ("--lvm", "--spikes")] {
            let o = run_in(&d, &[fa, a, fb, b]);
            assert_bad_input(&o, "are the same file");
            assert!(
                stderr(&o).contains(fa) && stderr(&o).contains(fb),
                "{}",
                stderr(&o)
            );
            assert!(
                !stderr(&o).contains("ran "),
                "the run went ahead: {}",
                stderr(&o)
            );
            assert!(!d.join("sub/x.csv").exists(), "{a} {b}: a file was written");
        }
    }
    // The LVM's stimulation record is an output too; a link to another output is that output.
    let o = run_in(&d, &["--lvm", "r.lvm", "--summary", "r.stimulation.csv"]);
    assert_bad_input(
        &o,
        "the stimulation record of --lvm and --summary are the same file",
    );
    std::os::unix::fs::symlink(d.join("sub/y.json"), d.join("y-link.json")).unwrap();
    let o = run_in(&d, &["--spikes", "sub/y.json", "--summary", "y-link.json"]);
    assert_bad_input(&o, "are the same file");
    // No output is one of the command's inputs.
    std::fs::copy(root().join(SCENE), d.join("s.toml")).unwrap();
    let o = culturesim_in(
        &d,
        &["run", "s.toml", "--duration", "1", "--summary", "./s.toml"],
    );
    assert_bad_input(&o, "is the scene, which this command reads");
    let o = culturesim_in(&d, &["build", "s.toml", "-o", "s.toml"]);
    assert_bad_input(&o, "is the scene, which this command reads");
    assert_eq!(
        std::fs::read(d.join("s.toml")).unwrap(),
        std::fs::read(root().join(SCENE)).unwrap()
    );
}

#[test]
fn a_dangling_link_is_refused_before_the_run_and_followed_where_it_can_be() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::os::unix::fs::symlink("/nonexistent/folder/s.json", d.join("dangling.json")).unwrap();
    let o = run_in(d, &["--summary", "dangling.json"]);
    assert_bad_input(
        &o,
        "--summary dangling.json: it is a symbolic link to /nonexistent/folder/s.json, in a folder that does not exist",
    );
    assert!(!stderr(&o).contains("ran "), "{}", stderr(&o));
    for flag in ["--lvm", "--spikes", "--record"] {
        let o = run_in(d, &[flag, "dangling.json"]);
        assert_bad_input(&o, "in a folder that does not exist");
    }
    // A link to a file that does not exist yet, in a folder that does: the file is written there
    // and the link stays a link.
    std::os::unix::fs::symlink(d.join("made.json"), d.join("link.json")).unwrap();
    let o = culturesim_in(
        d,
        &[
            "run",
            &scene_abs(),
            "--duration",
            "0.2",
            "--summary",
            "link.json",
        ],
    );
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(read_json(&d.join("made.json"))["steps"].as_u64() == Some(200));
    assert!(
        std::fs::symlink_metadata(d.join("link.json"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    // Other outputs that cannot be written are refused before the run too.
    let o = run_in(d, &["--plots", "made.json"]);
    assert_bad_input(&o, "--plots made.json: it is a file, not a folder");
    let o = run_in(d, &["--summary", "no/such/s.json"]);
    assert_bad_input(
        &o,
        "--summary no/such/s.json: the folder no/such does not exist",
    );
}

/// Run `args` and assert it is refused as bad input within `bound`, naming `needle`.
fn refused_within(args: &[&str], bound: Duration, needle: &str) {
    let t = Instant::now();
    let o = culturesim(args);
    assert!(t.elapsed() < bound, "{args:?} took {:?}", t.elapsed());
    assert_bad_input(&o, needle);
}

#[test]
fn endless_inputs_are_refused_within_a_time_bound() {
    let bound = Duration::from_secs(30);
    for dev in ["/dev/zero", "/dev/urandom"] {
        let device = format!("{dev} is a character device, not a file");
        refused_within(&["run", dev], bound, &device);
        refused_within(&["info", dev], bound, &device);
        refused_within(&["scene", dev], bound, &device);
        refused_within(&["build", dev, "-o", "/dev/null"], bound, &device);
        refused_within(&["sweep", dev], bound, &device);
        refused_within(&["run", SCENE, "--culture", dev], bound, &device);
        refused_within(&["loop", dev, "--fast"], bound, &device);
    }
    // A culture file must be a regular file: its size is known before it is read.
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    refused_within(
        &["run", SCENE, "--culture", path_str(&fifo)],
        bound,
        "is a pipe (FIFO), not a file",
    );
    // A scene may come down a pipe, but no more than the bound of a scene file.
    let writer = {
        let fifo = fifo.clone();
        std::thread::spawn(move || {
            use std::io::Write;
            if let Ok(mut f) = std::fs::OpenOptions::new().write(true).open(&fifo) {
                let block = vec![b'#'; 1 << 16];
                while f.write_all(&block).is_ok() {}
            }
        })
    };
    refused_within(
        &["scene", path_str(&fifo)],
        bound,
        "is larger than 16 MiB, the most culturesim reads from a scene file",
    );
    writer.join().unwrap();
    // A sweep's scene is read within the same bound.
    let sweep = dir.path().join("sweep.toml");
    std::fs::write(
        &sweep,
        "scene = \"/dev/zero\"\nout = \"out\"\n[grid]\n\"run.seed\" = [1]\n",
    )
    .unwrap();
    refused_within(
        &["sweep", path_str(&sweep)],
        bound,
        "scene: scene file /dev/zero is a character device",
    );
}

/// A culture file of the uniform scene built with seed 5.
fn culture_file(dir: &Path) -> PathBuf {
    let c = dir.join("c.culture");
    let o = culturesim(&["build", SCENE, "--seed", "5", "-o", path_str(&c)]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    c
}

fn run_summary(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["run", SCENE, "--engine", "cpu", "--duration", "2"];
    all.extend_from_slice(args);
    json_of(&culturesim(&all))
}

#[test]
fn seed_with_a_culture_file_seeds_the_run_and_the_summary_says_both() {
    let dir = tempfile::tempdir().unwrap();
    let c = culture_file(dir.path());
    let c = path_str(&c);
    // Without --seed, the culture's own seed, as before (the same run as building it here).
    let own = run_summary(&["--culture", c]);
    assert_eq!(
        (own["seed"].as_u64(), own["culture_seed"].as_u64()),
        (Some(5), Some(5))
    );
    let built = run_summary(&["--seed", "5"]);
    assert_eq!(own["spikes_total"], built["spikes_total"]);
    // With --seed (or --set run.seed), that seed: other noise, other spikes; the culture's seed
    // is still reported.
    let seven = run_summary(&["--culture", c, "--seed", "7"]);
    assert_eq!(
        (seven["seed"].as_u64(), seven["culture_seed"].as_u64()),
        (Some(7), Some(5))
    );
    assert_ne!(seven["spikes_total"], own["spikes_total"]);
    let set = run_summary(&["--culture", c, "--set", "run.seed=7"]);
    assert_eq!(set["spikes_total"], seven["spikes_total"]);
    assert_eq!(set["seed"].as_u64(), Some(7));
}

/// A sweep file in `dir`: the uniform scene on the CPU, `extra` lines after `out`.
fn sweep_file(dir: &Path, extra: &str, set: &str, grid: &str) -> PathBuf {
    let text = format!(
        "scene = {:?}\nout = \"out\"\n{extra}\n[set]\n\"run.engine\" = \"cpu\"\n{set}\n[grid]\n{grid}\n",
        scene_abs()
    );
    let p = dir.join("sweep.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn sweep_point_lists_run_on_the_sweep_s_engine() {
    let dir = tempfile::tempdir().unwrap();
    let f = sweep_file(
        dir.path(),
        "",
        "\"run.duration_s\" = 0.5",
        "\"run.seed\" = [1, 2]",
    );
    let o = culturesim(&["sweep", path_str(&f), "--point", "1,0"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    for k in 0..2 {
        let s = read_json(&dir.path().join(format!("out/points/{k}/summary.json")));
        assert_eq!(s["engine"], "cpu", "point {k}: {s}");
    }
}

#[test]
fn a_timed_out_point_leaves_nothing_hidden_behind() {
    let dir = tempfile::tempdir().unwrap();
    let f = sweep_file(
        dir.path(),
        "outputs = [\"lvm\"]\ntimeout_s = 0.5",
        "\"run.duration_s\" = 100000",
        "\"run.seed\" = [1]",
    );
    let o = culturesim(&["sweep", path_str(&f)]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    assert!(
        stderr(&o).contains("timed out after 0.5 s (timeout_s)"),
        "{}",
        stderr(&o)
    );
    let point = dir.path().join("out/points/0");
    assert!(
        hidden_files(&point).is_empty(),
        "{:?}",
        hidden_files(&point)
    );
    let failed = read_json(&point.join("failed.json"));
    assert!(
        failed["error"].as_str().unwrap().contains("timed out"),
        "{failed}"
    );
    assert!(!point.join("summary.json").exists());
}

/// Every point's files of two sweep outputs alike: the summary (timing keys aside), the LVM's
/// samples, no failure record beside a summary, nothing hidden left.
fn assert_same_points(a: &Path, b: &Path, points: usize) {
    for k in 0..points {
        let (pa, pb) = (a.join(format!("points/{k}")), b.join(format!("points/{k}")));
        assert_eq!(
            without_timing(read_json(&pa.join("summary.json"))),
            without_timing(read_json(&pb.join("summary.json"))),
            "point {k}"
        );
        let (la, lb) = (
            culturesim::io::lvm::read_lvm(&pa.join("pad_voltages.lvm")).unwrap(),
            culturesim::io::lvm::read_lvm(&pb.join("pad_voltages.lvm")).unwrap(),
        );
        assert_eq!(la.samples(), lb.samples(), "point {k}");
        assert!(
            la.columns == lb.columns,
            "point {k}: the LVM's samples differ"
        );
        assert_eq!(
            std::fs::read(pa.join("pad_voltages.stimulation.csv")).unwrap(),
            std::fs::read(pb.join("pad_voltages.stimulation.csv")).unwrap()
        );
        assert!(
            !pb.join("failed.json").exists(),
            "point {k}: a stale failed.json"
        );
        assert!(hidden_files(&pb).is_empty(), "{:?}", hidden_files(&pb));
    }
    assert_eq!(
        std::fs::read_to_string(a.join("results.csv")).unwrap(),
        std::fs::read_to_string(b.join("results.csv")).unwrap()
    );
}

const COLUMNS: &str =
    "columns = [\"spikes_total\", \"mean_rate_hz\", \"final_total_motion\"]\noutputs = [\"lvm\"]";

#[test]
fn two_sweeps_of_one_file_into_one_out_at_once_give_the_sequential_files() {
    let grid = "\"run.seed\" = [1, 2, 3, 4, 5, 6]";
    let set = "\"run.duration_s\" = 8";
    let seq = tempfile::tempdir().unwrap();
    let f = sweep_file(seq.path(), COLUMNS, set, grid);
    let o = culturesim(&["sweep", path_str(&f), "--jobs", "1"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));

    let both = tempfile::tempdir().unwrap();
    let f = sweep_file(both.path(), COLUMNS, set, grid);
    let start = || {
        bin()
            .args(["sweep", path_str(&f), "--jobs", "2"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (start(), start());
    for child in [a, b] {
        let o = child.wait_with_output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    assert_same_points(&seq.path().join("out"), &both.path().join("out"), 6);
}

#[test]
fn a_point_another_process_holds_is_waited_for_and_refused_to_a_single_point_run() {
    use culturesim::files::claim::Lock;
    let dir = tempfile::tempdir().unwrap();
    let f = sweep_file(
        dir.path(),
        COLUMNS,
        "\"run.duration_s\" = 1",
        "\"run.seed\" = [1, 2]",
    );
    let point0 = dir.path().join("out/points/0");
    std::fs::create_dir_all(&point0).unwrap();
    let held = Lock::try_lock(&point0.join(".point.lock"))
        .unwrap()
        .expect("the lock");
    // `--point` of a held point: refused with EX_TEMPFAIL, nothing of the point touched.
    let o = culturesim(&["sweep", path_str(&f), "--point", "0"]);
    assert_eq!(code(&o), 75, "{}", stderr(&o));
    assert!(
        stderr(&o).contains("point 0 is being run by another culturesim process"),
        "{}",
        stderr(&o)
    );
    assert!(!point0.join("log.txt").exists() && !point0.join("failed.json").exists());
    // A sweep puts the held point off, runs the rest, then waits for it; let go, it runs it.
    let mut sweep = bin()
        .args(["sweep", path_str(&f), "--jobs", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !dir.path().join("out/points/1/summary.json").exists() {
        assert!(t.elapsed() < Duration::from_secs(120), "point 1 never ran");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        sweep.try_wait().unwrap().is_none(),
        "the sweep did not wait for point 0"
    );
    assert!(!point0.join("summary.json").exists());
    drop(held);
    let status = sweep.wait().unwrap();
    assert_eq!(status.code(), Some(0));
    assert!(point0.join("summary.json").exists());
    let table = std::fs::read_to_string(dir.path().join("out/results.csv")).unwrap();
    assert_eq!(table.matches(",ok,").count(), 2, "{table}");
}

#[test]
fn messages_name_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // --map through a link to a full device names the map, not a temporary's extension.
    std::os::unix::fs::symlink("/dev/full", d.join("full.png")).unwrap();
    let o = culturesim_in(
        d,
        &[
            "build",
            &scene_abs(),
            "-o",
            "c.culture",
            "--map",
            "full.png",
        ],
    );
    assert_bad_input(&o, "/dev/full: No space left on device");
    assert!(!stderr(&o).contains(".tmp"), "{}", stderr(&o));
    assert!(
        !d.join("c.culture").exists(),
        "the culture file went into place without its map"
    );

    // A grid key given twice.
    let f = d.join("twice.toml");
    std::fs::write(
        &f,
        format!(
            "scene = {:?}\nout = \"o\"\n[grid]\n\"run.seed\" = [1]\n[grid.run]\nseed = [2]\n",
            scene_abs()
        ),
    )
    .unwrap();
    let o = culturesim(&["sweep", path_str(&f)]);
    assert_bad_input(
        &o,
        "grid.run.seed: `run.seed` is given twice, on lines 4 and 6",
    );

    // `out` naming a file: one error naming `out` and its line.
    let f = d.join("outfile.toml");
    std::fs::write(
        &f,
        format!(
            "scene = {:?}\nout = \"outfile.toml\"\n[grid]\n\"run.seed\" = [1, 2]\n",
            scene_abs()
        ),
    )
    .unwrap();
    let o = culturesim(&["sweep", path_str(&f)]);
    assert_bad_input(&o, "outfile.toml:2: out:");
    assert!(
        stderr(&o).contains("is a file, not a folder"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("point 0"), "{}", stderr(&o));

    // `columns` repeating a fixed column, a swept key, or itself.
    for (columns, needle) in [
        (
            "[\"status\"]",
            "columns.0: \"status\" is always a column of results.csv",
        ),
        (
            "[\"seed\", \"point\"]",
            "columns.1: \"point\" is always a column",
        ),
        ("[\"run.seed\"]", "columns.0: \"run.seed\" is a swept key"),
        (
            "[\"seed\", \"spikes_total\", \"seed\"]",
            "columns.2: \"seed\" is given twice (also columns.0)",
        ),
    ] {
        let f = d.join("columns.toml");
        std::fs::write(
            &f,
            format!(
                "scene = {:?}\nout = \"o\"\ncolumns = {columns}\n[grid]\n\"run.seed\" = [1]\n",
                scene_abs()
            ),
        )
        .unwrap();
        let o = culturesim(&["sweep", path_str(&f)]);
        assert_bad_input(&o, needle);
        assert!(stderr(&o).contains("columns.toml:3"), "{}", stderr(&o));
    }

    // Two applications of one drug at one start.
    let s = d.join("drug.toml");
    let app = |c: f64, start: f64| {
        format!(
            "[[pharmacology.applications]]\ndrug = \"bicuculline\"\nconcentration = {c:?}\nstart_s = {start:?}\n"
        )
    };
    std::fs::write(
        &s,
        format!(
            "[run]\nduration_s = 2.0\n{}{}",
            app(5.0, 1.0),
            app(10.0, 1.0)
        ),
    )
    .unwrap();
    let o = culturesim(&["scene", path_str(&s)]);
    assert_bad_input(
        &o,
        "pharmacology.applications.1.start_s: this bicuculline application starts at 1 s, as application 0 does",
    );
    assert!(stderr(&o).contains("later than 1 s"), "{}", stderr(&o));
    // An application after the end of the run: run, with a notice naming it.
    std::fs::write(&s, format!("[run]\nduration_s = 0.2\n{}", app(5.0, 100.0))).unwrap();
    let o = culturesim(&["run", path_str(&s), "--engine", "cpu"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(
        stderr(&o).contains(
            "pharmacology.applications.0: bicuculline starts at 100 s, when the run (0.2 s) is over"
        ),
        "{}",
        stderr(&o)
    );

    // An amplitude too large for the stimulation record's floats.
    let lvm = d.join("r.lvm");
    let o = culturesim(&["run", SCENE, "--duration", "0.2", "--lvm", path_str(&lvm)]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    std::fs::write(
        d.join("r.stimulation.csv"),
        "step,electrode,amplitude_mv\n0,12,1e300\n",
    )
    .unwrap();
    let o = culturesim(&["replay", path_str(&lvm)]);
    assert_bad_input(
        &o,
        "r.stimulation.csv:2: amplitude `1e300` mV is beyond what a stimulus holds",
    );

    // A list index too large for an integer; an enum key given a number.
    let o = culturesim(&[
        "scene",
        "--set",
        "stimulus.epochs.99999999999999999999999.pads=left",
    ]);
    assert_bad_input(
        &o,
        "`stimulus.epochs` has 5 entries, no index 99999999999999999999999",
    );
    let o = culturesim(&["scene", "--set", "culture.layout=5"]);
    assert_bad_input(
        &o,
        "culture.layout: expected `uniform` or `aggregated` (a name, written as a string); got the integer 5",
    );
    let o = culturesim(&["scene", "--set", "growth.model=true"]);
    assert_bad_input(
        &o,
        "growth.model: expected `gaussian` or `random_walk` (a name, written as a string); got the boolean true",
    );
    let o = culturesim(&["scene", "--set", "stimulus.epochs.0.pads=5"]);
    assert_bad_input(&o, "stimulus.epochs.0.pads: expected a pad set");

    // No survivors: the key, and where it was set.
    let o = culturesim(&[
        "run",
        SCENE,
        "--set",
        "plating.survival=0",
        "--duration",
        "1",
    ]);
    assert_bad_input(&o, "plating.survival: 0 kills every plated cell");
    assert!(
        stderr(&o).contains("from --set plating.survival=0"),
        "{}",
        stderr(&o)
    );
}

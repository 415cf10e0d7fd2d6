//! The Manus driver against its emulator on the in-memory bus, and `culturesim arm`. Pins: one
//! reply per 0x37F over a long run; motion in the commanded direction at the scene's yaw
//! speed, tracking the simulated arm within a cycle's motion; soft limits; the dead-man stop
//! within one cycle of its timeout; error status and lost link latch a stop until re-armed;
//! garbage is counted; the candump log parses back (with our parser and the socketcan crate's);
//! simulated-time runs are bit-for-bit repeatable; in real time `command` does not run the bus
//! and the arm moves at the commanded speed on the emulator's own clock (no wall-clock
//! thresholds: a loaded machine changes when things happen, not what); the CLI's exit codes.

use std::path::Path;

use culturesim::drivers::arm::{Arm, SimArm};
use culturesim::drivers::manus::candump::{self, Record};
use culturesim::drivers::manus::protocol::{self, Frame, PcFrame};
use culturesim::drivers::manus::{
    EmulatorConfig, Event, Fault, LinkState, ManusConfig, ManusDriver, MotionBox,
};
use culturesim::drivers::{ArmOptions, open_arm};
use culturesim::scene::{Arm as ArmScene, Scene};
use culturesim::scene::{ArmCommand, ArmDriver};

use crate::common::{assert_bad_input, code, culturesim, path_str, stderr, stdout};

fn config() -> ManusConfig {
    ManusConfig::from_scene(&ArmScene::default())
}

/// The emulated driver in simulated time, settled, quiet.
fn driver_with(cfg: ManusConfig, log: Option<&Path>) -> ManusDriver {
    let emu = EmulatorConfig::matching(&cfg);
    let mut d = ManusDriver::emulated(cfg, emu, log).expect("emulated driver");
    d.set_notifier(Box::new(|_| {}));
    d.settle().expect("emulator settles");
    d
}

fn driver(log: Option<&Path>) -> ManusDriver {
    driver_with(config(), log)
}

/// `command` once per 0.2 s decoder period for `seconds` (one long period would trip the
/// dead-man timer, by design).
fn periods(d: &mut dyn Arm, command: Option<ArmCommand>, seconds: f64) {
    for _ in 0..(seconds / 0.2).round() as usize {
        d.command(command, 0.2);
    }
}

/// Motion the reply lag can hide: two cycles at 10 deg/s.
const LAG_DEG: f64 = 1.25;

fn yaw(d: &ManusDriver) -> f64 {
    d.state().joints_deg[0]
}

fn read_log(path: &Path) -> Vec<Record> {
    let text = std::fs::read_to_string(path).expect("log written");
    candump::parse_log(&text).expect("every line is a candump record")
}

fn is_arm(id: u32) -> bool {
    [0x350, 0x360, 0x37F].contains(&id)
}

/// Replies decoded, with their time, in log order.
fn replies(log: &[Record]) -> Vec<(u64, PcFrame)> {
    let ids = protocol::Ids::default();
    log.iter()
        .filter(|r| !is_arm(r.frame.id()))
        .filter_map(|r| {
            protocol::decode_pc(&r.frame, &ids)
                .ok()
                .map(|p| (r.t_us, p))
        })
        .collect()
}

fn j1_units(p: &PcFrame) -> i8 {
    p.velocities().map_or(0, |(_, v)| v.axes[0])
}

#[test]
fn every_0x37f_gets_exactly_one_reply_over_a_long_run() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("long.log");
    let mut d = driver(Some(&log));
    // 2000 decoder periods (400 s simulated): left, right, none, hold, up, down.
    let words = [
        Some(ArmCommand::Left),
        Some(ArmCommand::Right),
        None,
        Some(ArmCommand::Hold),
        Some(ArmCommand::Up),
        Some(ArmCommand::Down),
    ];
    for k in 0..2000usize {
        d.command(words[(k / 7) % words.len()], 0.2);
    }
    let emu = d.with_emulator(|e| e.stats()).unwrap();
    d.shutdown();
    let r = d.report();
    assert_eq!(r.counters.slots, r.counters.replies);
    assert!(r.counters.slots > 6600, "{:?}", r.counters);
    assert_eq!(
        (emu.missed_slots, emu.extra_replies, emu.out_of_slot),
        (0, 0, 0),
        "{emu:?}"
    );
    assert_eq!(emu.out_of_range, 0, "{emu:?}");
    drop(d);
    let records = read_log(&log);
    let mut pending_slot = false;
    let mut replies_in_slot = 0;
    for (i, rec) in records.iter().enumerate() {
        let id = rec.frame.id();
        if is_arm(id) {
            if pending_slot {
                assert_eq!(
                    replies_in_slot, 1,
                    "slot before line {i} got {replies_in_slot} replies"
                );
            }
            pending_slot = id == 0x37F;
            replies_in_slot = 0;
        } else {
            assert!(
                pending_slot || replies_in_slot == 0,
                "frame outside a slot at line {i}: {rec:?}"
            );
            replies_in_slot += 1;
            assert!(replies_in_slot <= 1, "second reply at line {i}");
            assert!(
                [0x370, 0x371, 0x374].contains(&id),
                "unexpected reply {rec:?}"
            );
        }
    }
}

#[test]
fn left_turns_negative_right_positive_at_the_scene_speed_and_stops_at_the_limits() {
    let mut d = driver(None);
    let mut sim = SimArm::new(&ArmScene::default());
    for _ in 0..5 {
        d.command(Some(ArmCommand::Left), 0.2);
        sim.command(Some(ArmCommand::Left), 0.2);
    }
    assert!(
        (yaw(&d) - sim.state().joints_deg[0]).abs() <= LAG_DEG,
        "{} vs -10",
        yaw(&d)
    );
    for _ in 0..15 {
        d.command(Some(ArmCommand::Right), 0.2);
        sim.command(Some(ArmCommand::Right), 0.2);
    }
    assert!(
        (yaw(&d) - sim.state().joints_deg[0]).abs() <= LAG_DEG,
        "{} vs 20",
        yaw(&d)
    );
    d.command(None, 0.2);
    let held = yaw(&d);
    for _ in 0..5 {
        d.command(Some(ArmCommand::Hold), 0.2);
    }
    assert!(
        (yaw(&d) - held).abs() <= 0.61,
        "hold drifted from {held} to {}",
        yaw(&d)
    );
    // Far left: stops before -90 (the scene's yaw_min_deg), within one cycle's motion.
    for _ in 0..100 {
        d.command(Some(ArmCommand::Left), 0.2);
    }
    let s = d.state();
    assert!(
        s.joints_deg[0] >= -90.0 && s.joints_deg[0] <= -89.4,
        "{}",
        s.joints_deg[0]
    );
    assert!(s.at_limit);
    let emu = d.with_emulator(|e| e.joints_deg()[0]).unwrap();
    assert!((emu - s.joints_deg[0]).abs() < 0.05, "emulator {emu}");
    // And back the other way.
    periods(&mut d, Some(ArmCommand::Right), 1.0);
    assert!(yaw(&d) > -85.0 && !d.state().at_limit);
}

#[test]
fn the_emulators_own_limit_warning_holds_the_command_until_another() {
    let mut cfg = config();
    cfg.joint_limits_deg[0] = (-170.0, 170.0);
    let emu = EmulatorConfig {
        joint_limits_deg: [(-20.0, 20.0); 6],
        ..EmulatorConfig::matching(&cfg)
    };
    let mut d = ManusDriver::emulated(cfg, emu, None).unwrap();
    d.set_notifier(Box::new(|_| {}));
    d.settle().unwrap();
    for _ in 0..20 {
        d.command(Some(ArmCommand::Left), 0.2);
    }
    assert_eq!(yaw(&d), -20.0);
    assert!(d.state().at_limit);
    assert!(
        d.events()
            .iter()
            .any(|e| matches!(e, Event::Warning(s) if s.code() == 0x44))
    );
    let latched = d.with_emulator(|e| e.latched()).unwrap();
    assert_eq!(
        j1_units(&latched),
        0,
        "the driver stopped pushing: {latched:?}"
    );
    periods(&mut d, Some(ArmCommand::Right), 1.0);
    assert!(yaw(&d) > -12.0, "{}", yaw(&d));
}

#[test]
fn dead_man_stops_within_one_cycle_after_the_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("deadman.log");
    let mut d = driver(Some(&log));
    let t_cmd = (d.now_s() * 1e6) as u64;
    // One command, then 2 s of nothing from the backend.
    d.command(Some(ArmCommand::Left), 2.0);
    let after = yaw(&d);
    d.advance(1.0);
    assert_eq!(yaw(&d), after, "still moving after the dead-man stop");
    assert!(d.report().counters.deadman_stops == 1);
    d.shutdown();
    drop(d);
    let cfg = config();
    let moving: Vec<u64> = replies(&read_log(&log))
        .into_iter()
        .filter(|(t, p)| *t >= t_cmd && j1_units(p) != 0)
        .map(|(t, _)| t)
        .collect();
    let last = *moving.last().expect("it moved");
    let deadline = t_cmd + (cfg.deadman_s * 1e6) as u64;
    assert!(
        last <= deadline,
        "motion sent at {last} after the dead-man deadline {deadline}"
    );
    assert!(
        last + (cfg.cycle_s * 1e6) as u64 >= deadline,
        "stopped early: last motion {last}, deadline {deadline}"
    );
    // The arm stopped within one cycle of the timeout: its yaw is the rate times ~0.5 s.
    assert!((after + 5.0).abs() <= 0.61, "{after}");
}

#[test]
fn an_emulated_error_status_stops_the_driver_until_rearmed() {
    let mut d = driver(None);
    periods(&mut d, Some(ArmCommand::Right), 1.0);
    let before = yaw(&d);
    assert!(before > 10.0 - LAG_DEG, "{before}");
    d.with_emulator(|e| e.raise(0xC4));
    for _ in 0..5 {
        d.command(Some(ArmCommand::Right), 0.2);
    }
    let stopped = yaw(&d);
    assert!(
        stopped - before <= LAG_DEG,
        "moved {} after the error",
        stopped - before
    );
    let r = d.report();
    assert!(
        matches!(r.fault, Some(Fault::ArmError(s)) if s.code() == 0xC4),
        "{:?}",
        r.fault
    );
    assert_eq!(r.last_reply, Some(PcFrame::NoMotion));
    // The Arm interface reports it too (the closed loop's summary and exit code use this).
    let said = Arm::fault(&d).expect("a fault through the Arm interface");
    assert!(said.contains("0xc4 error: absolute encoder"), "{said}");
    // Cleared on the arm, the driver still refuses until re-armed.
    d.with_emulator(|e| e.clear_raised());
    periods(&mut d, Some(ArmCommand::Right), 1.0);
    assert_eq!(yaw(&d), stopped);
    d.rearm().unwrap();
    periods(&mut d, Some(ArmCommand::Right), 0.4); // box confirm, then motion
    periods(&mut d, Some(ArmCommand::Right), 1.0);
    assert!(yaw(&d) > stopped + 5.0, "{} vs {stopped}", yaw(&d));
    assert_eq!(Arm::fault(&d), None);
}

#[test]
fn a_silent_arm_is_a_lost_link_and_nothing_moves_after_it_returns_until_rearmed() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("silent.log");
    let mut d = driver(Some(&log));
    periods(&mut d, Some(ArmCommand::Left), 1.0);
    d.with_emulator(|e| e.set_silent(true));
    let t_silent = (d.now_s() * 1e6) as u64;
    periods(&mut d, Some(ArmCommand::Left), 1.0);
    let r = d.report();
    assert_eq!(r.link, LinkState::Lost);
    assert!(
        matches!(r.fault, Some(Fault::LinkLost { .. })),
        "{:?}",
        r.fault
    );
    assert!(
        d.events()
            .iter()
            .any(|e| matches!(e, Event::Fault(Fault::LinkLost { .. })))
    );
    d.with_emulator(|e| e.set_silent(false));
    let t_back = (d.now_s() * 1e6) as u64;
    for _ in 0..10 {
        d.command(Some(ArmCommand::Left), 0.2);
    }
    assert_eq!(d.report().link, LinkState::Up);
    let held = d.with_emulator(|e| e.joints_deg()[0]).unwrap();
    periods(&mut d, Some(ArmCommand::Left), 1.0);
    assert_eq!(
        d.with_emulator(|e| e.joints_deg()[0]).unwrap(),
        held,
        "moved before re-arm"
    );
    d.rearm().unwrap();
    let t_rearm = (d.now_s() * 1e6) as u64;
    periods(&mut d, Some(ArmCommand::Left), 1.0);
    assert!(d.with_emulator(|e| e.joints_deg()[0]).unwrap() < held - 5.0);
    d.shutdown();
    drop(d);
    let rs = replies(&read_log(&log));
    assert!(
        rs.iter().all(|(t, _)| *t < t_silent || *t >= t_back),
        "replies while silent"
    );
    let after: Vec<_> = rs
        .iter()
        .filter(|(t, _)| *t >= t_back && *t < t_rearm)
        .collect();
    assert!(after.len() >= 30);
    assert!(
        after.iter().all(|(_, p)| j1_units(p) == 0),
        "motion between return and re-arm"
    );
    // The arm had -2 latched: the first reply back is an explicit zero, then 0x370.
    assert!(
        matches!(after[0].1, PcFrame::Joint(v) if v.is_zero()),
        "{:?}",
        after[0]
    );
    assert_eq!(after.last().unwrap().1, PcFrame::NoMotion);
}

#[test]
fn garbage_frames_are_counted_and_the_driver_keeps_working() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("garbage.log");
    let mut d = driver(Some(&log));
    let garbage = [
        Frame::new(0x350, &[1, 2, 3]).unwrap(),
        Frame::new(0x360, &[]).unwrap(),
        Frame::new(0x0D4, &[0xAA; 8]).unwrap(),
        Frame::new(0x4D4, &[]).unwrap(),
        Frame::with_flags(0x37F, false, true, &[], 0).unwrap(),
        Frame::with_flags(0x1ABC_DEF0, true, false, &[9; 8], 8).unwrap(),
        Frame::new(0x371, &[0x7F; 8]).unwrap(),
    ];
    for round in 0..3 {
        for g in garbage {
            d.with_emulator(|e| e.inject(g));
        }
        d.command(
            Some(if round % 2 == 0 {
                ArmCommand::Left
            } else {
                ArmCommand::Right
            }),
            0.2,
        );
    }
    periods(&mut d, Some(ArmCommand::Left), 1.0);
    let r = d.report();
    assert_eq!(r.counters.malformed, 3 * 4, "{:?}", r.counters);
    assert_eq!(r.counters.unknown, 3 * 3, "{:?}", r.counters);
    assert_eq!(r.counters.slots, r.counters.replies);
    assert!(yaw(&d) < -8.0, "{}", yaw(&d));
    d.shutdown();
    drop(d);
    let records = read_log(&log);
    assert!(
        records.iter().any(|r| r.frame == garbage[5]),
        "garbage is logged as received"
    );
}

#[test]
fn the_candump_log_holds_only_valid_frames_and_parses_back() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.log");
    let mut d = driver(Some(&log));
    for w in ["left", "left", "right", "up", "down", "hold"] {
        d.command(ArmCommand::from_name(w), 0.2);
    }
    d.stop();
    d.shutdown();
    let counted = d.report().counters;
    drop(d);
    let records = read_log(&log);
    let ids = protocol::Ids::default();
    let received = records.iter().filter(|r| is_arm(r.frame.id())).count() as u64;
    assert_eq!(received, counted.frames_in);
    for r in &records {
        assert_eq!(r.iface, "emu0");
        let ok = if is_arm(r.frame.id()) {
            protocol::decode_arm(&r.frame, &ids).is_ok()
        } else {
            protocol::decode_pc(&r.frame, &ids).is_ok()
        };
        assert!(ok, "invalid frame in the log: {r:?}");
        // Each line re-formats to itself.
        assert_eq!(
            candump::parse_line(&candump::format_line(r.t_us, &r.iface, &r.frame)).unwrap(),
            *r
        );
    }
    assert!(records.windows(2).all(|w| w[0].t_us <= w[1].t_us));
    // The socketcan crate's candump reader (what canplayer-compatible tools read) agrees.
    let mut reader = socketcan::dump::Reader::from_file(&log).unwrap();
    let mut n = 0;
    while let Some(rec) = reader.next_record().expect("socketcan parses the line") {
        assert_eq!(rec.t_us, records[n].t_us);
        n += 1;
    }
    assert_eq!(n, records.len());
    // stop(): zeros, then 0x370 to the end.
    let rs = replies(&records);
    let last_motion = rs.iter().rposition(|(_, p)| {
        !matches!(p.velocities(), Some((_, v)) if v.is_zero()) && *p != PcFrame::NoMotion
    });
    assert_eq!(rs.last().unwrap().1, PcFrame::NoMotion);
    if let Some(i) = last_motion {
        let zeros = rs[i + 1..]
            .iter()
            .take_while(|(_, p)| matches!(p, PcFrame::Joint(v) if v.is_zero()))
            .count();
        assert!(zeros >= 3, "only {zeros} zero frames before 0x370");
    }
}

#[test]
fn simulated_time_runs_are_repeatable_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let log = dir.path().join(name);
        let mut d = driver(Some(&log));
        let mut states = Vec::new();
        for k in 0..300usize {
            let w = ["left", "right", "hold"][(k * 7 + k / 5) % 3];
            states.push(d.command(ArmCommand::from_name(w), 0.2));
        }
        drop(d);
        (states, std::fs::read_to_string(&log).unwrap())
    };
    let (a, la) = run("a.log");
    let (b, lb) = run("b.log");
    assert_eq!(a, b);
    assert_eq!(la, lb);
    assert!(la.lines().count() > 4000);
}

#[test]
fn cartesian_mode_moves_left_to_negative_base_yaw() {
    let mut cfg = config();
    cfg.mode = MotionBox::Cartesian;
    cfg.left = culturesim::drivers::manus::AxisMove {
        axis: 1,
        speed: 50.0,
    };
    cfg.right = culturesim::drivers::manus::AxisMove {
        axis: 1,
        speed: -50.0,
    };
    let mut d = driver_with(cfg, None);
    for _ in 0..10 {
        d.command(Some(ArmCommand::Left), 0.2);
    }
    let y = d.report().cartesian.unwrap().position_mm.y;
    assert!(
        (y - 99.0).abs() < 5.0,
        "Y {y} mm after 2 s at 45 units (49.5 mm/s)"
    );
    assert!(yaw(&d) < -10.0, "{}", yaw(&d));
}

#[test]
fn open_arm_builds_the_emulated_driver_and_refuses_bad_options() {
    let scene = Scene::default();
    let mut arm = open_arm(ArmDriver::ManusSim, &scene, &ArmOptions::default()).unwrap();
    periods(arm.as_mut(), Some(ArmCommand::Right), 1.0);
    assert!(
        arm.state().joints_deg[0] > 10.0 - LAG_DEG,
        "{:?}",
        arm.state()
    );
    arm.stop();
    let with_can = ArmOptions {
        can: Some("can0".into()),
        ..ArmOptions::default()
    };
    let e = open_arm(ArmDriver::ManusSim, &scene, &with_can)
        .err()
        .unwrap();
    assert!(format!("{e:#}").contains("--arm manus"), "{e:#}");
    let e = open_arm(ArmDriver::Manus, &scene, &ArmOptions::default())
        .err()
        .unwrap();
    assert!(format!("{e:#}").contains("--can"), "{e:#}");
    let missing = ArmOptions {
        can: Some("nocan9".into()),
        ..ArmOptions::default()
    };
    let e = open_arm(ArmDriver::Manus, &scene, &missing).err().unwrap();
    assert!(format!("{e:#}").contains("nocan9"), "{e:#}");
}

/// Reads of the emulator behind a real-time driver, all under one lock: its clock (µs), the
/// slots it has sent, its J1 (deg) and the J1 velocity it has latched (units).
fn emulator_now(d: &mut ManusDriver) -> (u64, u64, f64, i8) {
    d.with_emulator(|e| {
        (
            e.now_us().unwrap_or(0),
            e.stats().slots,
            e.joints_deg()[0],
            j1_units(&e.latched()),
        )
    })
    .expect("an emulated driver")
}

/// Call `command` (every few ms, as the loop would) until `done` holds of the emulator's
/// reads; a hang guard of 60 s of wall time, not a speed check.
fn command_until(
    d: &mut ManusDriver,
    command: Option<ArmCommand>,
    done: impl Fn((u64, u64, f64, i8)) -> bool,
) -> (u64, u64, f64, i8) {
    let guard = std::time::Instant::now();
    loop {
        d.command(command, 0.2);
        let now = emulator_now(d);
        if done(now) {
            return now;
        }
        assert!(
            guard.elapsed().as_secs() < 60,
            "no progress on the emulator's clock: {now:?}"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

#[test]
fn in_real_time_command_does_not_run_the_bus_and_the_arm_moves_on_the_emulators_clock() {
    // Dead-man and lost-link timeouts far beyond any scheduling stall, so that a loaded
    // machine changes when things happen but not what happens.
    let mut cfg = config();
    cfg.deadman_s = 60.0;
    cfg.link_timeout_s = 60.0;
    let bus = culturesim::drivers::manus::ManusBus::Emulated { realtime: true };
    let mut d = culturesim::drivers::manus::open_driver(cfg, bus, None, &Default::default())
        .expect("real-time emulated driver");
    d.set_notifier(Box::new(|_| {}));
    d.settle().expect("emulator settles");
    // `command` only sets the request: a 60 s period returns long before 1000 slots (60 s of
    // the emulator's 60 ms cycles) have passed, as it would not if it ran them.
    let (_, slots0, yaw0, _) = emulator_now(&mut d);
    d.command(Some(ArmCommand::Left), 60.0);
    let (_, slots1, _, _) = emulator_now(&mut d);
    assert!(
        slots1 - slots0 < 1000,
        "command ran the bus: {slots0} -> {slots1} slots"
    );
    // The commanded speed reaches the arm: J1 at -2 units (10 deg/s at 5 deg/s per unit).
    let (t1, _, yaw1, units) = command_until(&mut d, Some(ArmCommand::Left), |(_, _, _, u)| u != 0);
    assert_eq!(units, -2);
    // 0.8 s later on the emulator's own clock: moved left, never faster than commanded, and
    // at the commanded speed for the whole 0.8 s (nothing stopped it).
    let (t2, _, yaw2, units) =
        command_until(&mut d, Some(ArmCommand::Left), |(t, ..)| t >= t1 + 800_000);
    assert_eq!(units, -2, "motion stopped");
    let elapsed_s = (t2 - t1) as f64 * 1e-6;
    let moved = yaw2 - yaw1;
    assert!(
        (moved + 10.0 * elapsed_s).abs() < 1e-6,
        "J1 moved {moved} deg in {elapsed_s} s of the emulator's clock at -10 deg/s"
    );
    assert!(yaw2 < yaw0, "{yaw0} -> {yaw2}");
    // Stopped: the arm's motion is cleared, it holds still over the next slots, and once the
    // driver has read those slots it reports the arm's pose.
    d.stop();
    let (_, slots, held, _) = wait_for(&mut d, |(_, _, _, u)| u == 0);
    let (_, seen, later, _) = wait_for(&mut d, |(_, n, ..)| n >= slots + 5);
    assert_eq!(later, held, "the arm moved after stop()");
    let guard = std::time::Instant::now();
    while d.report().counters.slots < seen && guard.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let read = d.state().joints_deg[0];
    assert!(
        (read - held).abs() <= 0.05,
        "driver reads {read}, arm at {held}"
    );
}

/// Wait, without commanding, until `done` holds of the emulator's reads (60 s hang guard).
fn wait_for(
    d: &mut ManusDriver,
    done: impl Fn((u64, u64, f64, i8)) -> bool,
) -> (u64, u64, f64, i8) {
    let guard = std::time::Instant::now();
    loop {
        let now = emulator_now(d);
        if done(now) {
            return now;
        }
        assert!(guard.elapsed().as_secs() < 60, "no progress: {now:?}");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

// ---- the CLI ----

#[test]
fn cli_status_prints_the_decoded_status_and_positions() {
    let o = culturesim(&["arm", "--emulate", "status"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("status: 0x00 OK"), "{out}");
    assert!(out.contains("j5 60.0 deg"), "{out}");
    assert!(out.contains("gripper: 40000 raw counts"), "{out}");
}

#[test]
fn cli_jog_moves_and_logs_valid_frames() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("jog.log");
    let o = culturesim(&[
        "arm",
        "--emulate",
        "--can-log",
        path_str(&log),
        "jog",
        "j1",
        "-10",
        "2",
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let out = stdout(&o);
    let line = out.lines().find(|l| l.starts_with("jog j1")).expect(&out);
    let to: f64 = line
        .split("-> ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((to + 20.0).abs() <= 0.7, "{line}");
    let records = read_log(&log);
    assert!(
        records
            .iter()
            .any(|r| r.frame.id() == 0x374 && r.frame.data()[1] == 0xFE)
    );
    assert_eq!(replies(&records).last().unwrap().1, PcFrame::NoMotion);
    // Too fast: clamped to the ceiling, and said so.
    let o = culturesim(&["arm", "--emulate", "jog", "yaw", "500", "0.5"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(stderr(&o).contains("becomes 25 deg/s"), "{}", stderr(&o));
}

#[test]
fn cli_fold_out_and_in() {
    let o = culturesim(&["arm", "--emulate", "--folded", "fold-out"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(stdout(&o).contains("fold-out: done"), "{}", stdout(&o));
    let o = culturesim(&["arm", "--emulate", "fold-in"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(stdout(&o).contains("fold-in: done"));
    // Folded, a jog cannot enter the joint box: a clear error.
    let o = culturesim(&["arm", "--emulate", "--folded", "jog", "j1", "5", "1"]);
    assert_bad_input(&o, "fold-out first");
}

#[test]
fn cli_an_arm_error_during_a_jog_exits_1_and_names_it() {
    let o = culturesim(&[
        "arm",
        "--emulate",
        "--emulate-status",
        "0xC4@0.5",
        "jog",
        "j1",
        "10",
        "2",
    ]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    assert!(stdout(&o).contains("absolute encoder"), "{}", stdout(&o));
}

#[test]
fn cli_bad_arguments_and_missing_interfaces_exit_2() {
    assert_bad_input(&culturesim(&["arm", "--can", "nocan3", "status"]), "nocan3");
    assert_bad_input(
        &culturesim(&["arm", "--can", "can 0", "status"]),
        "interface name",
    );
    assert_bad_input(
        &culturesim(&["arm", "--can", "", "status"]),
        "interface name",
    );
    assert_bad_input(&culturesim(&["arm", "status"]), "--emulate");
    assert_bad_input(
        &culturesim(&["arm", "--can", "can0", "--emulate", "status"]),
        "cannot be used",
    );
    assert_bad_input(
        &culturesim(&["arm", "--emulate", "jog", "j7", "1", "1"]),
        "jog AXIS",
    );
    assert_bad_input(
        &culturesim(&["arm", "--emulate", "jog", "j1", "inf", "1"]),
        "SPEED",
    );
    assert_bad_input(
        &culturesim(&["arm", "--emulate", "jog", "j1", "1", "100"]),
        "SECONDS",
    );
    assert_bad_input(
        &culturesim(&["arm", "--emulate", "--silent", "status"]),
        "no Manus reply slot",
    );
    assert_bad_input(
        &culturesim(&["arm", "--emulate", "--emulate-status", "xyz", "status"]),
        "CODE",
    );
    assert_bad_input(
        &culturesim(&[
            "arm",
            "--emulate",
            "--can-log",
            "/nonexistent/dir/x.log",
            "status",
        ]),
        "--can-log",
    );
    assert_bad_input(
        &culturesim(&[
            "arm",
            "--emulate",
            "--set",
            "arm.yaw_speed_deg_per_s=1",
            "jog",
            "j1",
            "1",
            "1",
        ]),
        "left",
    );
}

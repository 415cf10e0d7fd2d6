//! Checks of the `[training]` table: rates, windows that close before the next stimulus,
//! criteria that can be met, electrode sets that name electrodes of the built-in array and keep
//! the response apart from the stimulated pads.

use super::{Checker, MAX_DURATION_S};
use crate::scene::{ArrayKind, PadSet, Scene, Training, TrainingProtocol};

/// Most stimuli of one cycle, cycles, baseline stimuli or yoked entries: beyond these a value is
/// a typo (a million stimuli at 1 Hz is 11 days).
const MAX_COUNT: u32 = 1_000_000;
/// Most pulses the tetanus protocol schedules (test pulses and tetanus pulses).
const MAX_EVENTS: u64 = 10_000_000;
/// Highest stimulation rate, Hz: one stimulus per 1 ms step.
const MAX_RATE_HZ: f64 = 1000.0;

pub(super) fn check_training(c: &mut Checker, s: &Scene) {
    let Some(t) = &s.training else { return };
    if let Some(a) = &t.amplitude_mv {
        c.finite(a);
    }
    c.within(&t.rate_hz, 0.001, MAX_RATE_HZ);
    c.within(&t.start_s, 0.0, MAX_DURATION_S);
    c.within(&t.rest_s, 0.0, MAX_DURATION_S);
    c.within(&t.window_start_ms, 0.0, 10_000.0);
    c.within(&t.window_end_ms, 0.0, 10_000.0);
    c.probability(&t.auto_max_ratio);
    c.count(&t.min_spikes, 1, MAX_COUNT, " spikes");
    c.count(&t.baseline_stimuli, 0, MAX_COUNT, " stimuli");
    if c.errors.is_empty() {
        if t.window_end_ms <= t.window_start_ms {
            let start = c.key(&t.window_start_ms);
            c.fail(
                &t.window_end_ms,
                format!(
                    "the window ends at {} ms, not after it starts ({start} = {} ms)",
                    t.window_end_ms, t.window_start_ms
                ),
            );
        } else if t.window_end_ms >= t.interval_ms() as f64 {
            let rate = c.key(&t.rate_hz);
            c.fail(
                &t.window_end_ms,
                format!(
                    "the window ends at {} ms, not before the next stimulus ({} ms later at \
                     {rate} = {} Hz): the response must be judged before the next stimulus",
                    t.window_end_ms,
                    t.interval_ms(),
                    t.rate_hz
                ),
            );
        }
    }
    pad_list(c, s, &t.probe, false);
    match t.protocol {
        TrainingProtocol::Contingent | TrainingProtocol::Yoked => cycles(c, s, t),
        TrainingProtocol::Tetanus => tetanus(c, s, t),
    }
}

/// The cycle protocols' keys.
fn cycles(c: &mut Checker, s: &Scene, t: &Training) {
    c.count(&t.cycles, 1, MAX_COUNT, " cycles");
    c.count(&t.criterion_stimuli, 1, 10_000, " stimuli");
    c.count(
        &t.criterion_responses,
        1,
        t.criterion_stimuli.max(1),
        " responses",
    );
    c.count(&t.max_stimuli, 1, MAX_COUNT, " stimuli");
    if t.auto_response() {
        if t.baseline_stimuli == 0 {
            let base = c.key(&t.baseline_stimuli);
            c.fail(
                &t.response,
                format!(
                    "\"auto\" chooses from the baseline's responses: {base} must be at least 1"
                ),
            );
        }
    } else {
        pad_list(c, s, &t.response, true);
    }
    if t.protocol == TrainingProtocol::Yoked {
        let n = t.yoked_stimuli.len();
        if n != 1 && n != t.cycles as usize {
            let cycles = c.key(&t.cycles);
            c.fail(
                &t.yoked_stimuli,
                format!(
                    "the yoked control needs the stimuli of each cycle: one number for every \
                     cycle, or {} (one per cycle, {cycles} = {}), got {n}",
                    t.cycles, t.cycles
                ),
            );
        }
        for v in &t.yoked_stimuli {
            c.count(v, 1, MAX_COUNT, " stimuli");
        }
    }
}

/// The tetanus protocol's keys.
fn tetanus(c: &mut Checker, s: &Scene, t: &Training) {
    pad_list(c, s, &t.tetanus, false);
    c.count(&t.baseline_stimuli, 1, MAX_COUNT, " test pulses per site");
    c.count(&t.tetanus_bursts, 0, MAX_COUNT, " bursts");
    c.count(&t.tetanus_pulses, 1, 10_000, " pulses");
    c.within(&t.tetanus_burst_rate_hz, 0.001, MAX_RATE_HZ);
    c.within(&t.tetanus_pulse_rate_hz, 0.001, MAX_RATE_HZ);
    // The schedule is made beforehand: its events must fit in memory.
    let sites = match &t.probe {
        PadSet::List(l) => l.len() as u64,
        PadSet::Named(_) => 0,
    };
    let events =
        2 * t.baseline_stimuli as u64 * sites + t.tetanus_bursts as u64 * t.tetanus_pulses as u64;
    if events > MAX_EVENTS {
        c.fail(
            &t.tetanus_bursts,
            format!(
                "{events} test and tetanus pulses are more than the {MAX_EVENTS} the tetanus \
                 protocol schedules"
            ),
        );
    }
    if c.errors.is_empty() {
        let burst_ms = t.tetanus_pulses as f64 * (1000.0 / t.tetanus_pulse_rate_hz).round();
        let period_ms = (1000.0 / t.tetanus_burst_rate_hz).round();
        if burst_ms > period_ms {
            let rate = c.key(&t.tetanus_burst_rate_hz);
            c.fail(
                &t.tetanus_pulses,
                format!(
                    "a burst of {} pulses at {} Hz lasts {burst_ms} ms, longer than the {period_ms} \
                     ms between bursts ({rate} = {} Hz)",
                    t.tetanus_pulses, t.tetanus_pulse_rate_hz, t.tetanus_burst_rate_hz
                ),
            );
        }
    }
}

/// A list of electrodes of the array: not empty, and (on the built-in array) names it has,
/// not the reference; a response set shares no electrode with the probe.
fn pad_list(c: &mut Checker, s: &Scene, pads: &PadSet, response: bool) {
    let names = match pads {
        PadSet::List(names) if !names.is_empty() => names,
        PadSet::List(_) => {
            c.fail(
                pads,
                "an empty list: name at least one electrode, e.g. [\"44\"]".into(),
            );
            return;
        }
        PadSet::Named(n) => {
            let hint = if response { ", or \"auto\"" } else { "" };
            c.fail(
                pads,
                format!("`{n}`: give a list of electrode names, e.g. [\"44\"]{hint}"),
            );
            return;
        }
    };
    if s.electrodes.array == ArrayKind::Mcs60mea200 {
        let all = crate::scene::mcs60_names();
        for name in names {
            if !all.iter().any(|n| n == name) {
                c.fail(pads, format!("no electrode named `{name}` in the array"));
            } else if *name == s.electrodes.reference {
                c.fail(
                    pads,
                    format!(
                        "`{name}` is the reference electrode, which records and stimulates nothing"
                    ),
                );
            }
        }
    }
    if response
        && let Some(t) = &s.training
        && let PadSet::List(probe) = &t.probe
        && let Some(n) = names.iter().find(|n| probe.contains(n))
    {
        c.fail(
            pads,
            format!(
                "`{n}` is also a probe electrode: its signal carries the stimulus artefact; \
                 choose response electrodes apart from the probe"
            ),
        );
    }
}

//! The tracker end to end on hand-made sessions: electrode bursts, evoked windows through the
//! streaming path (pulses at a batch's last step, spikes in the next batch), the neuron-level
//! bursts reported as they end.

use glam::Vec2;

use super::*;
use crate::culture::{Electrode, ElectrodeArray};

/// 8 pads on a line 200 µm apart, named a..h; h is the reference.
fn layout() -> ElectrodeArray {
    ElectrodeArray {
        electrodes: (0..8)
            .map(|i| Electrode {
                name: ((b'a' + i as u8) as char).to_string(),
                pos_um: Vec2::new(200.0 * i as f32, 0.0),
                diameter_um: 30.0,
            })
            .collect(),
        radius_um: 50.0,
        reference: Some(7),
    }
}

/// Feed `steps` dish states with `stim(t)` and `detected(t)`, and the neuron spikes in batches
/// of 100 steps after their dish states, as the session does; the events taken on the way.
fn run(
    tracker: &mut BurstTracker,
    steps: u64,
    stim: &dyn Fn(u64) -> Vec<f32>,
    detected: &dyn Fn(u64) -> Vec<usize>,
    neurons: &[(u64, u32)],
) -> Vec<BurstEvent> {
    let mut events = Vec::new();
    for b in (0..steps).step_by(100) {
        let n = 100.min(steps - b);
        for t in b..b + n {
            tracker.step(t, &stim(t), &detected(t));
        }
        let batch: Vec<(u32, u32)> = neurons
            .iter()
            .filter(|&&(s, _)| s >= b && s < b + n)
            .map(|&(s, i)| ((s - b) as u32, i))
            .collect();
        tracker.neuron_batch(b, n as usize, &batch);
        events.extend(tracker.take_events());
    }
    events
}

#[test]
fn synchronous_channel_bursts_are_network_bursts_of_every_recording_channel() {
    let l = layout();
    let mut t = BurstTracker::new(TrackerSetup {
        array: &l,
        detect_from_step: 1000,
        neurons: None,
        raster: false,
    });
    // From 2 s every 2 s: 6 spikes 10 ms apart on each of the 7 recording channels, channel c
    // 2c ms late (the chains overlap); nothing else.
    let detected = |s: u64| -> Vec<usize> {
        if s < 2000 {
            return Vec::new();
        }
        let k = s % 2000;
        (0..7)
            .filter(|&c| {
                k >= 2 * c as u64
                    && (k - 2 * c as u64) < 60
                    && (k - 2 * c as u64).is_multiple_of(10)
            })
            .collect()
    };
    run(&mut t, 20_000, &|_| vec![0.0; 8], &detected, &[]);
    let (a, events) = t.finish();
    assert!(events.is_empty() && a.neurons.is_none());
    assert_eq!(a.recording.len(), 7);
    let s = a.summary().electrodes;
    assert_eq!(s.network.count, 9);
    assert_eq!(s.network.recruitment.map(|q| q.p50), Some(1.0));
    // Channel 0's first spike to channel 6's last: 50 + 12 ms.
    assert_eq!(s.network.median_duration_ms, Some(62.0));
    assert_eq!(s.network.fraction_in_bursts, Some(1.0));
    assert_eq!(s.network.ibi_mean_s, Some(2.0));
    assert_eq!(s.network.ibi_cv, Some(0.0));
    assert_eq!(s.channel_bursts.count, 63);
    assert_eq!((s.from_s, s.to_s), (1.0, 20.0));
    let ev = a.electrode_events();
    assert_eq!(ev.len(), 9);
    assert_eq!(ev[0].electrodes, ["a", "b", "c", "d", "e", "f", "g"]);
    assert_eq!((ev[0].start_s, ev[0].end_s), (2.001, 2.063));
    // An epoch of 4 s from 5 s holds the bursts at 6 and 8 s.
    assert_eq!(a.summary_between(5_000, 9_000).electrodes.network.count, 2);
}

#[test]
fn evoked_windows_through_the_stream() {
    let l = layout();
    // Neuron 0 at pad a (near), neuron 1 1200 µm away (far), neuron 2 500 µm (neither).
    let pos = [
        Vec2::new(0.0, 0.0),
        Vec2::new(1200.0, 0.0),
        Vec2::new(500.0, 0.0),
    ];
    let mut t = BurstTracker::new(TrackerSetup {
        array: &l,
        detect_from_step: 0,
        neurons: Some(&pos),
        raster: true,
    });
    // Pulses on pad a at 3000 and at 7099, the last step of a batch: its early spikes come in
    // the next batch. Around each: channel b (200 µm, near) 100 ms before and 5 ms after,
    // channel f (1000 µm, far) 100 ms after; neuron 0 3 ms after, neuron 1 200 ms before and
    // 50 ms after, neuron 2 at 10 ms.
    let onsets = [3000u64, 7099];
    let stim = |s: u64| {
        let mut v = vec![0.0; 8];
        if onsets.contains(&s) {
            v[0] = 60.0;
        }
        v
    };
    let detected = |s: u64| -> Vec<usize> {
        let mut v = Vec::new();
        for &o in &onsets {
            if s + 100 == o || s == o + 5 {
                v.push(1);
            }
            if s == o + 100 {
                v.push(5);
            }
        }
        v
    };
    let mut spikes = Vec::new();
    for &o in &onsets {
        spikes.extend([(o - 200, 1), (o + 3, 0), (o + 10, 2), (o + 50, 1)]);
    }
    spikes.sort_unstable();
    run(&mut t, 10_000, &stim, &detected, &spikes);
    let (a, _) = t.finish();
    let e = a.evoked();
    assert_eq!(e.len(), 1);
    let g = &e[0];
    assert_eq!(
        (g.label.as_str(), g.pulses, g.min_interval_ms),
        ("a", 2, Some(4099))
    );
    let b = &g.electrodes[1];
    assert_eq!((b.name.as_str(), b.distance_um), ("b", 200.0));
    // 2 spikes per window over 2 × 500 ms, 2 × 25 ms, 2 × 275 ms.
    assert_eq!(
        (b.pre_hz, b.early_hz, b.late_hz),
        (Some(2.0), Some(40.0), Some(0.0))
    );
    let f = &g.electrodes[5];
    assert_eq!(f.late_hz, Some(2.0 / 0.55));
    assert_eq!(g.electrodes.len(), 7);
    // Near: a and b (0 and 200 µm); far: d..g (600 µm and more).
    let near = g.near.as_ref().unwrap();
    assert_eq!((near.electrodes, near.early_hz), (2, Some(20.0)));
    assert_eq!(g.far.as_ref().unwrap().electrodes, 4);
    let n = g.neurons.as_ref().unwrap();
    let (nn, nf) = (n.near.as_ref().unwrap(), n.far.as_ref().unwrap());
    assert_eq!(
        (nn.neurons, nn.pre_hz, nn.early_hz, nn.late_hz),
        (1, Some(0.0), Some(40.0), Some(0.0))
    );
    assert_eq!(
        (nf.neurons, nf.pre_hz, nf.early_hz),
        (1, Some(2.0), Some(0.0))
    );
    assert_eq!(nf.late_hz, Some(2.0 / 0.55));
    let r = a.neurons.as_ref().unwrap().raster.as_ref().unwrap();
    assert_eq!((r.kept_neurons, r.spikes.len()), (3, 8));
}

#[test]
fn neuron_bursts_are_reported_as_they_end() {
    let l = layout();
    let pos: Vec<Vec2> = (0..200).map(|i| Vec2::new(i as f32 * 10.0, 0.0)).collect();
    let mut t = BurstTracker::new(TrackerSetup {
        array: &l,
        detect_from_step: 0,
        neurons: Some(&pos),
        raster: false,
    });
    // One spike every 10 ms (baseline 1 per bin), and at 5 s every neuron within 20 ms.
    let mut spikes: Vec<(u64, u32)> = (0..10_000u64)
        .filter(|s| s.is_multiple_of(10))
        .map(|s| (s, ((s / 10) % 200) as u32))
        .collect();
    spikes.extend((0..200u32).map(|i| (5_000 + (i % 20) as u64, i)));
    spikes.sort_unstable();
    let events = run(&mut t, 10_000, &|_| vec![0.0; 8], &|_| Vec::new(), &spikes);
    assert_eq!(events.len(), 1, "{events:?}");
    let e = &events[0];
    assert_eq!((e.level, e.start_s, e.end_s), ("neurons", 5.0, 5.02));
    assert_eq!((e.members, e.recruitment), (200, 1.0));
    let (a, rest) = t.finish();
    assert!(rest.is_empty());
    let s = a.summary().neurons.unwrap();
    assert_eq!((s.network.count, s.neurons), (1, 200));
}

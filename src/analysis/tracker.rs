//! [`BurstTracker`]: the streaming collector the session feeds — each dish state's stimulus and
//! detected spikes ([`BurstTracker::step`]), each engine batch's neuron spikes
//! ([`BurstTracker::neuron_batch`]) — and that ends as an [`Analysis`]
//! ([`BurstTracker::finish`]).
//!
//! Electrode level: every detected spike's step is kept (a `u32` per spike: 59 channels at
//! 4 Hz are 3.4 MB per hour), and Wagenaar's rule runs at the end, when each channel's mean
//! rate over the record is known. Neuron level: the [`PopulationDetector`] runs as the spikes
//! come, [`MAX_PULSE_STEPS`] behind the stimulus (so that a pulse is known before the spikes
//! after it), keeping O(neurons) state and one count per 10 ms; each burst is reported when
//! it ends ([`BurstTracker::take_events`]).

use std::collections::VecDeque;

use glam::Vec2;

use super::evoked::{MAX_PULSE_STEPS, NeuronWindows, PulseFinder, Windows};
use super::population::{NeuronBurst, PopulationDetector, PopulationRule};
use super::{Analysis, BurstEvent, FAR_UM, NEAR_UM, NeuronAnalysis, RasterSample};
use crate::culture::ElectrodeArray;
use crate::scene::PadSet;

/// Most distinct stimulated pad sets followed for evoked responses; pulses on further sets are
/// counted as ignored.
pub const MAX_GROUPS: usize = 8;

/// What the tracker needs to know of a session.
#[derive(Debug, Clone, Copy)]
pub struct TrackerSetup<'a> {
    pub array: &'a ElectrodeArray,
    /// The first step the detector can detect at (`detector.window`): the electrode
    /// statistics start there.
    pub detect_from_step: u64,
    /// Soma positions, µm (neuron i at `[i]`), where the session has neurons.
    pub neurons: Option<&'a [Vec2]>,
    /// Keep a sample of the neuron raster for `--plots`.
    pub raster: bool,
}

/// The neuron side of the tracker.
#[derive(Debug, Clone)]
struct NeuronSide {
    pos: Vec<Vec2>,
    /// Spikes received but not yet analysed: (step, neuron), in step order.
    queue: VecDeque<(u64, u32)>,
    /// Every step before this has been received.
    received: u64,
    detector: PopulationDetector,
    windows: NeuronWindows,
    /// Pulses not yet fed to `windows`: onset, group.
    unfed: Vec<(u64, usize)>,
    raster: Option<RasterSample>,
}

/// The streaming collector (see the module doc).
#[derive(Debug, Clone)]
pub struct BurstTracker {
    names: Vec<String>,
    pads: Vec<Vec2>,
    reference: Option<usize>,
    detect_from: u64,
    channel_steps: Vec<Vec<u32>>,
    steps: u64,
    finder: PulseFinder,
    groups: Vec<Vec<usize>>,
    pulses: Vec<(u64, usize)>,
    pulses_ignored: u64,
    neurons: Option<NeuronSide>,
    events: Vec<BurstEvent>,
    /// The array's named pad sets, to label pulse groups.
    named: Vec<(String, Vec<usize>)>,
}

impl BurstTracker {
    pub fn new(setup: TrackerSetup<'_>) -> BurstTracker {
        let array = setup.array;
        let pads = array.electrodes.len();
        let neurons = setup.neurons.map(|pos| NeuronSide {
            pos: pos.to_vec(),
            queue: VecDeque::new(),
            received: 0,
            detector: PopulationDetector::new(pos, PopulationRule::default()),
            windows: NeuronWindows::new(Windows::default()),
            unfed: Vec::new(),
            raster: setup.raster.then(|| RasterSample::new(pos)),
        });
        BurstTracker {
            names: array.electrodes.iter().map(|e| e.name.clone()).collect(),
            pads: array.electrodes.iter().map(|e| e.pos_um).collect(),
            reference: array.reference,
            detect_from: setup.detect_from_step,
            channel_steps: vec![Vec::new(); pads],
            steps: 0,
            finder: PulseFinder::default(),
            groups: Vec::new(),
            pulses: Vec::new(),
            pulses_ignored: 0,
            neurons,
            events: Vec::new(),
            named: ["left", "right", "all"]
                .iter()
                .filter_map(|&n| {
                    let set = array.pads(&PadSet::Named(n.into()), "pads").ok()?;
                    Some((n.to_string(), set))
                })
                .collect(),
        }
    }

    /// Dish state `t` (in order from 0): each pad's stimulus at that step and the channels the
    /// detector found a spike on.
    pub fn step(&mut self, t: u64, stim: &[f32], detected: &[usize]) {
        self.steps = self.steps.max(t + 1);
        self.finder.push(t, stim);
        let step = u32::try_from(t).unwrap_or(u32::MAX);
        for &c in detected {
            if let Some(v) = self.channel_steps.get_mut(c) {
                v.push(step);
            }
        }
    }

    /// The neuron spikes of an engine batch of `steps` steps from `first_step` ((batch step,
    /// neuron), in step order). Analysed once the stimulus is known
    /// [`MAX_PULSE_STEPS`] beyond them.
    pub fn neuron_batch(&mut self, first_step: u64, steps: usize, spikes: &[(u32, u32)]) {
        let Some(side) = self.neurons.as_mut() else {
            return;
        };
        side.queue
            .extend(spikes.iter().map(|&(s, n)| (first_step + s as u64, n)));
        side.received = side.received.max(first_step + steps as u64);
        let upto = side
            .received
            .min(self.steps.saturating_sub(MAX_PULSE_STEPS));
        self.release(upto);
    }

    /// Neuron-level bursts that ended since the last call, for the `/bursts` topic.
    pub fn take_events(&mut self) -> Vec<BurstEvent> {
        std::mem::take(&mut self.events)
    }

    /// Whether the session has neurons.
    pub fn has_neurons(&self) -> bool {
        self.neurons.is_some()
    }

    /// Take the pulses found so far into the groups.
    fn collect_pulses(&mut self) {
        for mut p in self.finder.take() {
            // A stimulus wider than the layout names no pad beyond it.
            p.pads.retain(|&q| q < self.pads.len());
            if p.pads.is_empty() {
                continue;
            }
            let g = match self.groups.iter().position(|g| *g == p.pads) {
                Some(g) => g,
                None if self.groups.len() < MAX_GROUPS => {
                    if let Some(side) = self.neurons.as_mut() {
                        let classes = classes(&side.pos, &self.pads, &p.pads);
                        side.windows.add_group(classes);
                    }
                    self.groups.push(p.pads.clone());
                    self.groups.len() - 1
                }
                None => {
                    self.pulses_ignored += 1;
                    continue;
                }
            };
            self.pulses.push((p.onset, g));
            if let Some(side) = self.neurons.as_mut() {
                side.unfed.push((p.onset, g));
            }
        }
    }

    /// Analyse the neuron spikes of every step before `upto`.
    fn release(&mut self, upto: u64) {
        self.collect_pulses();
        let Some(side) = self.neurons.as_mut() else {
            return;
        };
        side.unfed.sort_unstable();
        let mut next = 0;
        while let Some(&(s, n)) = side.queue.front() {
            if s >= upto {
                break;
            }
            while next < side.unfed.len() && side.unfed[next].0 <= s {
                let (t, g) = side.unfed[next];
                side.windows.pulse(t, g);
                next += 1;
            }
            side.queue.pop_front();
            side.detector.spike(s, n);
            side.windows.spike(s, n);
            if let Some(r) = side.raster.as_mut() {
                r.push(s, n, &side.pos);
            }
        }
        while next < side.unfed.len() && side.unfed[next].0 < upto {
            let (t, g) = side.unfed[next];
            side.windows.pulse(t, g);
            next += 1;
        }
        side.unfed.drain(..next);
        side.detector.advance_to(upto);
        let ended = side.detector.take_ended();
        self.events.extend(ended.iter().map(neuron_event));
    }

    /// The record is over: analyse everything. Also returns the neuron-level bursts that ended
    /// since the last [`BurstTracker::take_events`].
    pub fn finish(mut self) -> (Analysis, Vec<BurstEvent>) {
        let steps = self.steps;
        if let Some(side) = self.neurons.as_mut() {
            side.received = side.received.max(steps);
        }
        let upto = self.neurons.as_ref().map_or(steps, |s| s.received);
        self.release(upto);
        let neurons = self.neurons.take().map(|mut side| {
            side.detector.finish(upto);
            let ended = side.detector.take_ended();
            self.events.extend(ended.iter().map(neuron_event));
            let class_sizes = self
                .groups
                .iter()
                .map(|g| {
                    let c = classes(&side.pos, &self.pads, g);
                    [
                        c.iter().filter(|&&k| k == 0).count(),
                        c.iter().filter(|&&k| k == 1).count(),
                    ]
                })
                .collect();
            NeuronAnalysis {
                steps: upto,
                spikes: side.detector.spikes(),
                bins: side.detector.bins().to_vec(),
                bursts: side.detector.bursts().to_vec(),
                evoked: side.windows.counts.clone(),
                class_sizes,
                raster: side.raster,
                pos: side.pos,
            }
        });
        let labels = self
            .groups
            .iter()
            .map(|g| match self.named.iter().find(|(_, set)| set == g) {
                Some((name, _)) => name.clone(),
                None => {
                    let names: Vec<&str> = g.iter().map(|&p| self.names[p].as_str()).collect();
                    names.join(",")
                }
            })
            .collect();
        let analysis = Analysis::new(
            self.names,
            self.pads,
            self.reference,
            self.detect_from,
            steps,
            self.channel_steps,
            self.groups,
            labels,
            self.pulses,
            self.pulses_ignored,
            neurons,
        );
        (analysis, self.events)
    }
}

/// Each neuron's class for a pulse on `group`: 0 within [`NEAR_UM`] of its nearest pad, 1 at
/// [`FAR_UM`] or more, 2 between.
fn classes(pos: &[Vec2], pads: &[Vec2], group: &[usize]) -> Vec<u8> {
    pos.iter()
        .map(|&p| {
            let d = group
                .iter()
                .filter_map(|&g| pads.get(g))
                .map(|&q| p.distance(q))
                .fold(f32::INFINITY, f32::min);
            if d <= NEAR_UM as f32 {
                0
            } else if d >= FAR_UM as f32 {
                1
            } else {
                2
            }
        })
        .collect()
}

/// A neuron-level burst as a `/bursts` message.
fn neuron_event(b: &NeuronBurst) -> BurstEvent {
    BurstEvent {
        level: "neurons",
        start_s: b.start_ms as f64 / 1000.0,
        end_s: b.end_ms as f64 / 1000.0,
        spikes: b.spikes,
        members: b.neurons,
        recruitment: b.recruitment,
        electrodes: Vec::new(),
        start_um: Some([b.start_um.x as f64, b.start_um.y as f64]),
    }
}

//! The caller's stimulation (pulses of the scene's shape, any waveform) and drugs applied while
//! a simulation runs.

use std::collections::BTreeMap;

use super::{Simulation, SimulationError};
use crate::engine::Network;
use crate::scene::{Application, Drug, PadSet};
use crate::session::SessionError;

/// Stimulation the caller gave: `values` (`steps × columns`, mV) on `pads` from step `start`;
/// one column is the same on every pad. Held as given, so its memory is the caller's array's.
#[derive(Debug, Clone)]
pub(super) struct Segment {
    pub(super) start: u64,
    pub(super) pads: Vec<usize>,
    pub(super) columns: usize,
    pub(super) values: Vec<f32>,
}

impl Segment {
    pub(super) fn end(&self) -> u64 {
        self.start + (self.values.len() / self.columns.max(1)) as u64
    }

    /// Pad `j`'s (of `pads`) amplitude at step `t` (within the segment).
    fn at(&self, t: u64, j: usize) -> f32 {
        let row = (t - self.start) as usize * self.columns;
        self.values[row + if self.columns == 1 { 0 } else { j }]
    }
}

/// One stimulation the caller gave (for the stimulation table of an NWB file).
#[derive(Debug, Clone)]
pub(super) struct UserRow {
    pub(super) pad: usize,
    pub(super) start: u64,
    pub(super) stop: u64,
    pub(super) amplitude_mv: f64,
    pub(super) pulse_width_ms: f64,
    pub(super) pulse_rate_hz: f64,
}

impl Simulation {
    /// Electrode indices of `names` (`left`, `right`, `all`, `none` or electrode names).
    pub fn pads_of(&self, names: &[String]) -> Result<Vec<usize>, SimulationError> {
        let set = match names {
            [one] if ["left", "right", "all", "none"].contains(&one.as_str()) => {
                PadSet::Named(one.clone())
            }
            _ => PadSet::List(names.to_vec()),
        };
        let pads = self.rig.culture.array.pads(&set, "pads")?;
        if let Some(r) = self
            .rig
            .culture
            .array
            .reference
            .filter(|r| pads.contains(r))
        {
            return Err(SimulationError::Invalid(format!(
                "pads: electrode {} is the reference electrode; it records nothing and \
                 stimulates nothing",
                self.rig.culture.array.electrodes[r].name
            )));
        }
        Ok(pads)
    }

    /// One pulse of the scene's shape (`stimulus.pulse_width_ms` wide) on `pads` from the next
    /// step, at `amplitude_mv` (the scene's `stimulus.amplitude_mv` when `None`).
    pub fn stimulate(
        &mut self,
        pads: &[String],
        amplitude_mv: Option<f64>,
    ) -> Result<(), SimulationError> {
        let idx = self.pads_of(pads)?;
        let s = &self.loaded.scene.stimulus;
        let amplitude = amplitude_mv.unwrap_or(s.amplitude_mv);
        if !amplitude.is_finite() || amplitude.abs() > f32::MAX as f64 {
            return Err(SimulationError::Invalid(format!(
                "amplitude_mv: {amplitude} is not a finite 32-bit amplitude"
            )));
        }
        let width = s.pulse_width_ms.round().max(1.0) as u64;
        let t0 = self.time_ms();
        self.user.push(Segment {
            start: t0,
            pads: idx.clone(),
            columns: 1,
            values: vec![amplitude as f32; width as usize],
        });
        for &p in &idx {
            self.user_rows.push(UserRow {
                pad: p,
                start: t0,
                stop: t0 + width,
                amplitude_mv: amplitude,
                pulse_width_ms: width as f64,
                pulse_rate_hz: 0.0,
            });
        }
        Ok(())
    }

    /// A pulse of `width` steps at `amplitude_mv` on the pads `idx` from step `t0` (the
    /// training protocol's stimuli), recorded as the caller's stimulation is.
    pub(super) fn push_pulse(&mut self, t0: u64, idx: &[usize], amplitude_mv: f32, width: u64) {
        self.user.push(Segment {
            start: t0,
            pads: idx.to_vec(),
            columns: 1,
            values: vec![amplitude_mv; width as usize],
        });
        for &p in idx {
            self.user_rows.push(UserRow {
                pad: p,
                start: t0,
                stop: t0 + width,
                amplitude_mv: amplitude_mv as f64,
                pulse_width_ms: width as f64,
                pulse_rate_hz: 0.0,
            });
        }
    }

    /// Any per-step waveform on `pads` from the next step: `waveform` holds `steps × columns`
    /// amplitudes (mV), `columns` 1 (the same on every pad) or one per pad.
    pub fn set_stimulus(
        &mut self,
        pads: &[String],
        waveform: &[f32],
        columns: usize,
    ) -> Result<(), SimulationError> {
        let idx = self.pads_of(pads)?;
        if columns != 1 && columns != idx.len() {
            return Err(SimulationError::Invalid(format!(
                "waveform: {columns} columns for {} pads; give one column (the same on every \
                 pad) or one per pad",
                idx.len()
            )));
        }
        if columns == 0 || !waveform.len().is_multiple_of(columns) {
            return Err(SimulationError::Invalid(format!(
                "waveform: {} values do not make rows of {columns}",
                waveform.len()
            )));
        }
        if let Some(i) = waveform.iter().position(|v| !v.is_finite()) {
            return Err(SimulationError::Invalid(format!(
                "waveform: value {i} is {}, not an amplitude",
                waveform[i]
            )));
        }
        let steps = (waveform.len() / columns) as u64;
        let t0 = self.time_ms();
        self.user.push(Segment {
            start: t0,
            pads: idx.clone(),
            columns,
            values: waveform.to_vec(),
        });
        for (j, &p) in idx.iter().enumerate() {
            let peak = (0..steps as usize)
                .map(|k| waveform[k * columns + if columns == 1 { 0 } else { j }].abs())
                .fold(0.0f32, f32::max);
            self.user_rows.push(UserRow {
                pad: p,
                start: t0,
                stop: t0 + steps,
                amplitude_mv: peak as f64,
                pulse_width_ms: f64::NAN,
                pulse_rate_hz: f64::NAN,
            });
        }
        Ok(())
    }

    /// Apply `drug` at `concentration` (the scene's units: µM, TTX nM) from now, washing in
    /// over `wash_in_s` (0: at once), as a `[[pharmacology.applications]]` entry starting now
    /// would. The engine is reopened on the new schedule and its state carried over.
    pub fn apply_drug(
        &mut self,
        drug: &str,
        concentration: f64,
        wash_in_s: f64,
    ) -> Result<(), SimulationError> {
        let drug: Drug =
            serde_json::from_value(serde_json::Value::String(drug.into())).map_err(|_| {
                SimulationError::Invalid(format!(
                    "drug: `{drug}` is not one of bicuculline, cnqx, apv, ttx"
                ))
            })?;
        if !(concentration.is_finite() && concentration >= 0.0) {
            return Err(SimulationError::Invalid(format!(
                "concentration: {concentration} must be a finite number ≥ 0 ({})",
                drug.unit()
            )));
        }
        if !(wash_in_s.is_finite() && wash_in_s >= 0.0) {
            return Err(SimulationError::Invalid(format!(
                "wash_in_s: {wash_in_s} must be a finite number of seconds ≥ 0"
            )));
        }
        let start_s = self.time_ms() as f64 / 1000.0;
        let mut pharmacology = self.loaded.scene.pharmacology.clone();
        pharmacology.applications.push(Application {
            drug,
            concentration,
            start_s,
            wash_in_s,
        });
        self.set_pharmacology(pharmacology)
    }

    /// Run on a new drug schedule: the state saved, the network rebuilt with it, the engine
    /// reopened and the state restored.
    pub(super) fn set_pharmacology(
        &mut self,
        pharmacology: crate::scene::Pharmacology,
    ) -> Result<(), SimulationError> {
        let mut scene = self.loaded.scene.clone();
        scene.pharmacology = pharmacology;
        let errors = crate::scene::validate::validate(&scene);
        if !errors.is_empty() {
            return Err(SimulationError::Invalid(
                errors
                    .iter()
                    .map(|e| format!("{}: {}", e.key, e.message))
                    .collect::<Vec<_>>()
                    .join("; "),
            ));
        }
        let state = self.rig.engine.save_state().map_err(SessionError::from)?;
        let mut net =
            Network::from_culture(&self.rig.culture, &scene).map_err(SessionError::from)?;
        net.seed = self.rig.net.seed;
        let engine = crate::session::open_engine(net, &self.engine_options, &mut |_| {})?;
        self.rig.replace_engine(engine);
        self.rig
            .engine
            .restore_state(&state)
            .map_err(SessionError::from)?;
        self.loaded.scene.pharmacology = scene.pharmacology;
        Ok(())
    }

    /// Write the caller's stimulation for the batch of `n` steps from `first` over the
    /// schedule's in `amps`, drop what it used up, and return the pads stimulated at each step
    /// it touched (the epoch's and the caller's, sorted), in step order.
    pub(super) fn apply_user(&mut self, first: u64, n: usize) -> Vec<(u64, Vec<usize>)> {
        let pads = self.rig.pads();
        let stimulus = &self.rig.stimulus;
        let upto = first + n as u64;
        let mut on: BTreeMap<u64, Vec<usize>> = BTreeMap::new();
        for seg in &self.user {
            for t in seg.start.max(first)..seg.end().min(upto) {
                let at = (t - first) as usize * pads;
                let pads_on = on
                    .entry(t)
                    .or_insert_with(|| stimulus.epoch_at(t).map_or(Vec::new(), |e| e.pads.clone()));
                for (j, &p) in seg.pads.iter().enumerate() {
                    self.amps[at + p] = seg.at(t, j);
                    if !pads_on.contains(&p) {
                        pads_on.push(p);
                    }
                }
            }
        }
        self.user.retain(|seg| seg.end() > upto);
        on.into_iter()
            .map(|(t, mut p)| {
                p.sort_unstable();
                (t, p)
            })
            .collect()
    }
}

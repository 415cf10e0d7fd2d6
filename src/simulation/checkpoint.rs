//! Checkpoints: a simulation's state saved and gone back to.

use super::report::EpochCounts;
use super::stimulation::Segment;
use super::{Simulation, SimulationError};
use crate::engine::SimState;
use crate::session::SessionError;

/// A saved state of a simulation ([`Simulation::save_state`]).
#[derive(Clone)]
pub struct Checkpoint {
    /// The culture it is of: its seed and size.
    culture: (u64, usize, usize),
    engine: SimState,
    /// The extracellular readout's state, where the scene has one: its waveforms still to
    /// come, noise filters and artefact residuals, so the samples after a restore are the
    /// ones the first pass rendered.
    readout: Option<crate::readout::extracellular::ExtracellularState>,
    chain: crate::session::ChainState,
    stats: crate::session::RunStats,
    counts: Vec<EpochCounts>,
    user: Vec<Segment>,
    user_rows: usize,
    pharmacology: crate::scene::Pharmacology,
    history: Option<(u64, u64)>,
}

impl Checkpoint {
    /// Its time, ms.
    pub fn time_ms(&self) -> u64 {
        self.engine.step
    }
}

impl Simulation {
    /// Save the culture's state, the time, the caller's pending stimulation and the backend's,
    /// the arm's and the summary's state, to go back to with [`Simulation::restore_state`].
    pub fn save_state(&mut self) -> Result<Checkpoint, SimulationError> {
        let chain = self.rig.chain.state().ok_or_else(|| {
            SimulationError::Invalid("this simulation's arm cannot be checkpointed".into())
        })?;
        Ok(Checkpoint {
            culture: self.culture_id(),
            engine: self.rig.engine.save_state().map_err(SessionError::from)?,
            readout: self.rig.dish.extracellular.as_ref().map(|x| x.save_state()),
            chain,
            stats: self.rig.stats.clone(),
            counts: self.counts.clone(),
            user: self.user.clone(),
            user_rows: self.user_rows.len(),
            pharmacology: self.loaded.scene.pharmacology.clone(),
            history: self.history.as_ref().map(|h| (h.steps(), h.spikes())),
        })
    }

    /// Go back (or forward) to a saved state: the culture, the time and everything
    /// [`Simulation::save_state`] saved; the NWB history is cut back to it. A simulation
    /// writing files (LVM, spikes, a recording) cannot: its files cannot be unwritten.
    pub fn restore_state(&mut self, c: &Checkpoint) -> Result<(), SimulationError> {
        if self.files {
            return Err(SimulationError::Invalid(
                "restore_state: this simulation writes files (LVM, spikes or a recording) as \
                 it runs, and what they hold cannot be unwritten"
                    .into(),
            ));
        }
        if c.culture != self.culture_id() {
            let (seed, n, s) = c.culture;
            let (seed2, n2, s2) = self.culture_id();
            return Err(SimulationError::Invalid(format!(
                "restore_state: the state is of another culture (seed {seed}, {n} neurons, {s} \
                 synapses); this one is seed {seed2}, {n2} neurons, {s2} synapses"
            )));
        }
        if c.pharmacology != self.loaded.scene.pharmacology {
            self.set_pharmacology(c.pharmacology.clone())?;
        }
        self.rig
            .engine
            .restore_state(&c.engine)
            .map_err(SessionError::from)?;
        if let (Some(x), Some(saved)) = (self.rig.dish.extracellular.as_mut(), &c.readout) {
            x.restore_state(saved);
        }
        self.rig.chain.restore(c.chain.clone());
        self.rig.stats = c.stats.clone();
        self.counts = c.counts.clone();
        self.user = c.user.clone();
        self.user_rows.truncate(c.user_rows);
        if let (Some(h), Some((steps, spikes))) = (self.history.as_mut(), c.history) {
            h.truncate(steps, spikes)?;
        }
        Ok(())
    }

    /// What tells cultures apart for a checkpoint: the seed they were built with, neurons and
    /// synapses.
    fn culture_id(&self) -> (u64, usize, usize) {
        (
            self.rig.culture.seed,
            self.rig.net.neurons(),
            self.rig.net.synapses(),
        )
    }
}

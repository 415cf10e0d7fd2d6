//! One [`GpuBatch`] shared by K sessions, each on its own thread with an [`Engine`] of its own
//! (a [`Lane`]): what a sweep's `gpu_batch` runs.
//!
//! **Assembly.** [`tickets`] hands out K [`Ticket`]s. Each session builds its culture and
//! network as usual, then [`Ticket::join`]s with it; the join returns once every ticket has
//! joined or been dropped (a point that failed before it had a network), and the last to arrive
//! uploads every joined network as one batch. If the batch cannot be built, every join gets the
//! error.
//!
//! **Stepping.** The cultures of a batch step together. A lane's `step_batch` hands in its
//! request and waits; when every live lane has one, the batch runs the largest number of steps
//! that no request exceeds (and no more than the batch was built for), gives each lane those
//! steps' output, and lanes whose request is complete return. So sessions whose batches differ in
//! length (`run.batch_steps`, `closed_loop.batch_ms`) still share the engine, and each lane gets
//! exactly the output its own engine would give (the batch's cultures are bit-identical to their
//! single runs, `pack`). A lane that is dropped (its session ended or failed) leaves its culture
//! running without stimulation, its output discarded.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};

use super::GpuBatch;
use crate::engine::{
    BatchOutput, Engine, EngineError, EngineKind, EngineOptions, Network, SimState,
};
use crate::scene::GpuFloat;

/// Tickets for `k` sessions to share one GPU batch in `float_mode`.
pub fn tickets(k: usize, float_mode: GpuFloat) -> Vec<Ticket> {
    let shared = Arc::new(Shared {
        state: Mutex::new(State {
            phase: Phase::Gathering {
                joined: (0..k).map(|_| None).collect(),
                open: k,
            },
        }),
        changed: Condvar::new(),
        float_mode,
    });
    (0..k)
        .map(|index| {
            Ticket(Arc::new(TicketInner {
                shared: shared.clone(),
                index,
                used: Mutex::new(false),
            }))
        })
        .collect()
}

/// A place in a GPU batch being assembled: joined once, with a network; dropped unused (its
/// last clone), it withdraws. Clones share the place.
#[derive(Clone)]
pub struct Ticket(Arc<TicketInner>);

impl std::fmt::Debug for Ticket {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Ticket({})", self.0.index)
    }
}

struct TicketInner {
    shared: Arc<Shared>,
    index: usize,
    used: Mutex<bool>,
}

impl Drop for TicketInner {
    fn drop(&mut self) {
        let used = self.used.get_mut().map(|u| *u).unwrap_or(true);
        if !used {
            let mut st = self.shared.lock();
            st.resolve(self.index, None, self.shared.float_mode);
            self.shared.changed.notify_all();
        }
    }
}

struct Shared {
    state: Mutex<State>,
    changed: Condvar,
    float_mode: GpuFloat,
}

impl Shared {
    /// The state, even if a session panicked while holding it (its lane is then gone; the
    /// others go on).
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn wait<'a>(&self, g: MutexGuard<'a, State>) -> MutexGuard<'a, State> {
        self.changed.wait(g).unwrap_or_else(|e| e.into_inner())
    }
}

struct State {
    phase: Phase,
}

/// Why a session could not take or use its place in a shared GPU batch. The batch's own
/// failures are shared by every lane (`Arc`).
#[derive(Debug, Clone, thiserror::Error)]
pub enum LaneError {
    #[error("this place in the GPU batch was already taken")]
    Taken,
    #[error("gpu_batch: this point's run.gpu_float ({point:?}) is not its batch's ({batch:?})")]
    FloatMode { point: GpuFloat, batch: GpuFloat },
    #[error("no session joined the GPU batch")]
    NoneJoined,
    #[error("gpu_batch: {0}")]
    Build(Arc<EngineError>),
    #[error("this session left the GPU batch")]
    Left,
    #[error("the GPU batch is not built yet")]
    NotBuilt,
    #[error("the GPU batch is not running")]
    NotRunning,
    /// A step of the whole batch failed.
    #[error("{0}")]
    Step(Arc<EngineError>),
}

/// A joined network and the options its session asked for.
struct Joined {
    net: Network,
    max_batch: usize,
    raster_capacity: u32,
}

enum Phase {
    Gathering {
        joined: Vec<Option<Joined>>,
        /// Tickets neither joined nor withdrawn.
        open: usize,
    },
    Running(Box<Running>),
    /// The batch could not be built (every lane gets this).
    Failed(LaneError),
}

struct Running {
    batch: GpuBatch,
    /// Culture of each ticket (None: withdrawn).
    culture_of: Vec<Option<usize>>,
    lanes: Vec<Slot>,
}

/// One culture's lane.
#[derive(Default)]
struct Slot {
    live: bool,
    request: Option<Request>,
    result: Option<Result<BatchOutput, Arc<EngineError>>>,
}

struct Request {
    stim: Vec<f32>,
    steps: usize,
    done: usize,
    out: BatchOutput,
}

impl State {
    /// Ticket `index` joined (`Some`) or withdrew; the last to resolve builds the batch.
    fn resolve(&mut self, index: usize, joined: Option<Joined>, float_mode: GpuFloat) {
        let Phase::Gathering {
            joined: all, open, ..
        } = &mut self.phase
        else {
            return;
        };
        all[index] = joined;
        *open -= 1;
        if *open > 0 {
            return;
        }
        let all = std::mem::take(all);
        self.phase = build(all, float_mode);
    }
}

/// The batch of every joined network (in ticket order), with the largest batch length and
/// raster any session asked for.
fn build(all: Vec<Option<Joined>>, float_mode: GpuFloat) -> Phase {
    let mut culture_of = Vec::with_capacity(all.len());
    let (mut nets, mut max_batch, mut raster) = (Vec::new(), 1, 0);
    for j in all {
        match j {
            Some(j) => {
                culture_of.push(Some(nets.len()));
                max_batch = max_batch.max(j.max_batch);
                raster = raster.max(j.raster_capacity);
                nets.push(j.net);
            }
            None => culture_of.push(None),
        }
    }
    if nets.is_empty() {
        return Phase::Failed(LaneError::NoneJoined);
    }
    let k = nets.len();
    match GpuBatch::new(nets, float_mode, max_batch, raster, false) {
        Ok(batch) => Phase::Running(Box::new(Running {
            batch,
            culture_of,
            lanes: (0..k)
                .map(|_| Slot {
                    live: true,
                    ..Slot::default()
                })
                .collect(),
        })),
        Err(e) => Phase::Failed(LaneError::Build(Arc::new(e))),
    }
}

impl Ticket {
    /// Join the batch with this session's network and engine options (their batch length and
    /// raster capacity; the engine must be the GPU in the tickets' float mode). Returns once
    /// the batch is built: this culture's lane, or why the batch could not be built.
    pub fn join(&self, net: Network, opts: &EngineOptions) -> Result<Lane, EngineError> {
        let inner = &self.0;
        let shared = &inner.shared;
        {
            let mut used = inner.used.lock().unwrap_or_else(|e| e.into_inner());
            if *used {
                return Err(LaneError::Taken.into());
            }
            *used = true;
        }
        let mode_ok = opts.gpu_float == shared.float_mode;
        let joined = mode_ok.then(|| Joined {
            max_batch: opts.batch_steps.max(1),
            raster_capacity: opts.raster_for(&net),
            net: net.clone(),
        });
        let mut st = shared.lock();
        st.resolve(inner.index, joined, shared.float_mode);
        shared.changed.notify_all();
        if !mode_ok {
            return Err(LaneError::FloatMode {
                point: opts.gpu_float,
                batch: shared.float_mode,
            }
            .into());
        }
        loop {
            match &st.phase {
                Phase::Gathering { .. } => st = shared.wait(st),
                Phase::Failed(why) => return Err(why.clone().into()),
                Phase::Running(r) => {
                    let culture = r.culture_of[inner.index].ok_or(LaneError::Left)?;
                    return Ok(Lane {
                        shared: shared.clone(),
                        culture,
                        cultures: r.batch.cultures(),
                        adapter: format!(
                            "{}, culture {} of a batch of {}",
                            r.batch.adapter(),
                            culture + 1,
                            r.batch.cultures()
                        ),
                        net,
                    });
                }
            }
        }
    }
}

/// One session's culture in a shared GPU batch (module doc).
pub struct Lane {
    shared: Arc<Shared>,
    culture: usize,
    cultures: usize,
    adapter: String,
    net: Network,
}

impl Lane {
    /// Its culture's index in the batch, and the batch's size.
    pub fn place(&self) -> (usize, usize) {
        (self.culture, self.cultures)
    }
}

/// Run rounds while every live lane has a request (module doc).
fn run_rounds(r: &mut Running) {
    loop {
        let live: Vec<usize> = (0..r.lanes.len()).filter(|&c| r.lanes[c].live).collect();
        if live.is_empty() || live.iter().any(|&c| r.lanes[c].request.is_none()) {
            return;
        }
        let steps = live
            .iter()
            .filter_map(|&c| r.lanes[c].request.as_ref().map(|q| q.steps - q.done))
            .min()
            .unwrap_or(0)
            .min(r.batch.max_batch());
        // Each lane's own slice of its request; a culture without a request gets zeros.
        let pads: Vec<usize> = r.batch.networks().iter().map(Network::pads).collect();
        let zeros = vec![0.0; steps * pads.iter().copied().max().unwrap_or(0)];
        let refs: Vec<&[f32]> = (0..r.lanes.len())
            .map(|c| match &r.lanes[c].request {
                Some(q) => &q.stim[q.done * pads[c]..(q.done + steps) * pads[c]],
                None => &zeros[..steps * pads[c]],
            })
            .collect();
        let mut outs = vec![BatchOutput::default(); r.lanes.len()];
        let result = r
            .batch
            .step_cultures(&refs, steps, &mut outs)
            .map_err(Arc::new);
        for (c, out) in outs.into_iter().enumerate() {
            let slot = &mut r.lanes[c];
            let Some(q) = slot.request.as_mut() else {
                continue;
            };
            match &result {
                Err(e) => {
                    slot.result = Some(Err(e.clone()));
                    slot.request = None;
                }
                Ok(()) => {
                    append(&mut q.out, out);
                    q.done += steps;
                    if q.done == q.steps
                        && let Some(q) = slot.request.take()
                    {
                        slot.result = Some(Ok(q.out));
                    }
                }
            }
        }
        if result.is_err() {
            return;
        }
    }
}

/// `more` (the next steps) appended to `out`.
fn append(out: &mut BatchOutput, more: BatchOutput) {
    if out.steps == 0 {
        *out = more;
        return;
    }
    let shift = out.steps as u32;
    out.readout.extend_from_slice(&more.readout);
    out.spike_counts.extend_from_slice(&more.spike_counts);
    out.spikes
        .extend(more.spikes.iter().map(|&(s, i)| (s + shift, i)));
    out.raster_dropped += more.raster_dropped;
    out.faults += more.faults;
    out.steps += more.steps;
}

impl Lane {
    fn with_running<T>(
        &self,
        f: impl FnOnce(&mut Running) -> Result<T, EngineError>,
    ) -> Result<T, EngineError> {
        let mut st = self.shared.lock();
        match &mut st.phase {
            Phase::Running(r) => f(r),
            Phase::Failed(why) => Err(why.clone().into()),
            Phase::Gathering { .. } => Err(LaneError::NotBuilt.into()),
        }
    }
}

impl Engine for Lane {
    fn kind(&self) -> EngineKind {
        EngineKind::Gpu
    }

    fn adapter(&self) -> String {
        self.adapter.clone()
    }

    fn network(&self) -> &Network {
        &self.net
    }

    fn step(&self) -> u64 {
        self.with_running(|r| Ok(r.batch.step())).unwrap_or(0)
    }

    fn step_batch(
        &mut self,
        stim: &[f32],
        steps: usize,
        out: &mut BatchOutput,
    ) -> Result<(), EngineError> {
        let pads = self.net.pads();
        crate::engine::check_stim(stim, steps, pads)?;
        let c = self.culture;
        let mut st = self.shared.lock();
        {
            let Phase::Running(r) = &mut st.phase else {
                return Err(LaneError::NotRunning.into());
            };
            if steps == 0 {
                *out = BatchOutput {
                    first_step: r.batch.step(),
                    pads,
                    ..BatchOutput::default()
                };
                return Ok(());
            }
            r.lanes[c].request = Some(Request {
                stim: stim[..steps * pads].to_vec(),
                steps,
                done: 0,
                out: BatchOutput::default(),
            });
            run_rounds(r);
        }
        self.shared.changed.notify_all();
        loop {
            if let Phase::Running(r) = &mut st.phase
                && let Some(result) = r.lanes[c].result.take()
            {
                return match result {
                    Ok(o) => {
                        *out = o;
                        Ok(())
                    }
                    Err(e) => Err(LaneError::Step(e).into()),
                };
            }
            st = self.shared.wait(st);
        }
    }

    fn save_state(&mut self) -> Result<SimState, EngineError> {
        let c = self.culture;
        self.with_running(|r| r.batch.save_state(c))
    }

    fn restore_state(&mut self, state: &SimState) -> Result<(), EngineError> {
        let c = self.culture;
        self.with_running(|r| r.batch.restore_state(c, state))
    }
}

impl Drop for Lane {
    fn drop(&mut self) {
        let mut st = self.shared.lock();
        if let Phase::Running(r) = &mut st.phase {
            let slot = &mut r.lanes[self.culture];
            slot.live = false;
            slot.request = None;
            run_rounds(r);
        }
        drop(st);
        self.shared.changed.notify_all();
    }
}

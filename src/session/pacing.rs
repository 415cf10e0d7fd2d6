//! Time: the stop flag (Ctrl-C, SIGTERM), wall-clock pacing of real-time sessions, their lag
//! and deadline misses, the real-time factor, and latency histograms. Simulated time is in 1 ms
//! steps; a real-time session treats step k as "arrived" k ms after its start, as a DAQ delivers
//! samples.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;

/// The session's clock: started when the simulation loop starts.
pub struct Pacer {
    t0: Instant,
    realtime: bool,
    stop: Option<Arc<AtomicBool>>,
    lag_sum: f64,
    lag_max: f64,
    lag_n: u64,
    missed: u64,
}

/// Wall-clock pacing of a real-time loop.
#[derive(Debug, Clone, Serialize)]
pub struct Realtime {
    /// Steps of batches that finished after the next batch was due.
    pub deadline_misses: u64,
    pub max_lag_ms: f64,
    pub mean_lag_ms: f64,
    /// Steps run.
    pub steps: u64,
}

impl Pacer {
    /// A clock paced by the wall clock when `realtime`, free-running otherwise; `stop`, when
    /// raised, ends the session at the next check.
    pub fn start(realtime: bool, stop: Option<Arc<AtomicBool>>) -> Pacer {
        Pacer {
            t0: Instant::now(),
            realtime,
            stop,
            lag_sum: 0.0,
            lag_max: 0.0,
            lag_n: 0,
            missed: 0,
        }
    }

    /// The stop flag was raised.
    pub fn stopped(&self) -> bool {
        self.stop
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
    }

    /// Wall milliseconds since the start.
    pub fn wall_ms(&self) -> f64 {
        self.t0.elapsed().as_secs_f64() * 1000.0
    }

    pub fn wall_seconds(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// The session clock for an event at simulated time `sim_ms`: the wall clock in real time,
    /// simulated time otherwise (so `--fast` latencies are the simulated ones).
    pub fn clock_ms(&self, sim_ms: f64) -> f64 {
        if self.realtime {
            self.wall_ms()
        } else {
            sim_ms
        }
    }

    /// In real time, wait until `step` ms have passed since the start (returns at once
    /// otherwise, or when the time has already come).
    pub fn wait_until_step(&self, step: u64) {
        if self.realtime {
            let due = Duration::from_millis(step);
            let el = self.t0.elapsed();
            if el < due {
                std::thread::sleep(due - el);
            }
        }
    }

    /// A batch of `n` steps from `b0` finished: its lag behind the wall clock (real time only);
    /// it missed its deadline when it finished after the next batch was due.
    pub fn batch_done(&mut self, b0: u64, n: u64) {
        if !self.realtime {
            return;
        }
        let lag = self.wall_ms() - (b0 + n) as f64;
        self.lag_sum += lag;
        self.lag_n += 1;
        self.lag_max = self.lag_max.max(lag);
        if lag > n as f64 {
            self.missed += n;
        }
    }

    pub fn report(&self, steps: u64) -> Realtime {
        let any = self.lag_n > 0;
        Realtime {
            deadline_misses: self.missed,
            max_lag_ms: if any { self.lag_max } else { 0.0 },
            mean_lag_ms: if any {
                self.lag_sum / self.lag_n as f64
            } else {
                0.0
            },
            steps,
        }
    }
}

/// Simulated seconds per wall second (infinite when no wall time passed).
pub fn realtime_factor(bio_s: f64, wall_s: f64) -> f64 {
    if wall_s > 0.0 {
        bio_s / wall_s
    } else {
        f64::INFINITY
    }
}

/// Median and maximum of a latency, ms (`null` when nothing was measured).
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    pub median: Option<f64>,
    pub max: Option<f64>,
    pub count: u64,
}

/// A latency histogram in 0.1 ms bins up to 100 s (bounded memory however long the run).
pub struct Histogram {
    bins: Vec<u64>,
    count: u64,
    max: f64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    const BIN_MS: f64 = 0.1;
    const BINS: usize = 1_000_000;

    pub fn new() -> Self {
        Self {
            bins: Vec::new(),
            count: 0,
            max: f64::NEG_INFINITY,
        }
    }

    /// Add `n` samples of `ms` (negative clamps to 0; non-finite is ignored).
    pub fn add(&mut self, ms: f64, n: u64) {
        if n == 0 || !ms.is_finite() {
            return;
        }
        let ms = ms.max(0.0);
        let b = ((ms / Self::BIN_MS) as usize).min(Self::BINS - 1);
        if self.bins.len() <= b {
            self.bins.resize(b + 1, 0);
        }
        self.bins[b] += n;
        self.count += n;
        self.max = self.max.max(ms);
    }

    pub fn latency(&self) -> Latency {
        if self.count == 0 {
            return Latency {
                median: None,
                max: None,
                count: 0,
            };
        }
        let half = self.count.div_ceil(2);
        let mut seen = 0;
        let mut median = 0.0;
        for (b, &n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= half {
                median = (b as f64 + 0.5) * Self::BIN_MS;
                break;
            }
        }
        Latency {
            median: Some(median.min(self.max)),
            max: Some(self.max),
            count: self.count,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_median_and_max() {
        let mut h = Histogram::new();
        assert!(h.latency().median.is_none());
        for ms in [1.0, 2.0, 3.0, 100.0] {
            h.add(ms, 1);
        }
        h.add(2.0, 3);
        let l = h.latency();
        assert_eq!(l.count, 7);
        assert!((l.median.unwrap() - 2.05).abs() < 1e-9, "{l:?}");
        assert_eq!(l.max, Some(100.0));
    }

    #[test]
    fn a_free_running_pacer_records_no_lag() {
        let mut p = Pacer::start(false, None);
        p.wait_until_step(1_000_000);
        p.batch_done(0, 10);
        let r = p.report(10);
        assert_eq!((r.deadline_misses, r.max_lag_ms, r.steps), (0, 0.0, 10));
        assert_eq!(p.clock_ms(42.0), 42.0);
        assert!(!p.stopped());
    }

    #[test]
    fn the_stop_flag_is_seen() {
        let flag = Arc::new(AtomicBool::new(false));
        let p = Pacer::start(false, Some(flag.clone()));
        assert!(!p.stopped());
        flag.store(true, Ordering::Relaxed);
        assert!(p.stopped());
    }
}

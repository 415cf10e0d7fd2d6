//! How much memory building (and then simulating) a scene's culture needs, estimated from the
//! scene alone, so that a size within every cap that still needs tens of GiB — a dish of 10⁶ µm,
//! a 0.1 µm site, a density on `bench`'s enlarged dish — is refused before any allocation, with
//! the key and the memory it would take, instead of aborting with "memory allocation failed".
//!
//! The estimate is a lower bound of the large buffers: the plasma fractal's `(2^k + 1)²` f64
//! grid and the adhesion map's f32 per site; per expected plated cell its position, type, bin and
//! simulation state; per expected synapse the growth rows, the CSR (target, weight, delay) and
//! the engine's packed copy.

use super::{AdhesionSource, Scene};

/// Bytes per plated cell: position, type, spatial-hash entries and the engines' per-neuron
/// state (v, u, parameters, input ring) — an underestimate, so the refusal is never wrong.
const BYTES_PER_CELL: f64 = 64.0;
/// Bytes per synapse: the growth edge (8), the CSR (10) and the engine's packed word and weight (8).
const BYTES_PER_SYNAPSE: f64 = 26.0;

/// The estimate, and the key most responsible for it.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub bytes: f64,
    pub key: Dominant,
}

/// What most of the memory goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dominant {
    /// The site grid: `dish.site_um` (and the dish's size).
    Sites,
    /// The cells and their synapses: `plating.density_per_mm2`.
    Cells,
}

impl Dominant {
    /// The scene key to change: the field of `scene` it names.
    pub fn field(self, scene: &Scene) -> &f64 {
        match self {
            Dominant::Sites => &scene.dish.site_um,
            Dominant::Cells => &scene.plating.density_per_mm2,
        }
    }
}

/// Estimate the memory `scene`'s culture needs (the scene is assumed otherwise valid).
pub fn estimate(scene: &Scene) -> Estimate {
    let n = scene.dish.sites_per_side() as f64;
    let grid = match scene.plating.adhesion {
        AdhesionSource::Plasma => {
            // The fractal's side: the smallest 2^k with 2^k + 1 >= n, plus one.
            let mut size = 2.0f64;
            while size + 1.0 < n {
                size *= 2.0;
            }
            (size + 1.0).powi(2) * 8.0 + n * n * 4.0
        }
        // The image resampled to the sites (f32), plus the decoded image at about that size.
        AdhesionSource::Image => n * n * 8.0,
        // The map (f32) and the centres, at most one per site.
        AdhesionSource::Clusters => n * n * 4.0 + n * n * 16.0,
    };
    let plated = scene.plating.density_per_mm2 * scene.dish.area_mm2();
    let alive = plated * scene.plating.survival;
    let cells = plated * BYTES_PER_CELL + alive * scene.growth.mean_out_degree * BYTES_PER_SYNAPSE;
    Estimate {
        bytes: grid + cells,
        key: if grid >= cells {
            Dominant::Sites
        } else {
            Dominant::Cells
        },
    }
}

/// The memory this machine has, bytes (`MemTotal` of `/proc/meminfo`; 16 GiB where unknown).
pub fn machine_bytes() -> f64 {
    let total = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
    });
    total.map(|kib| kib * 1024.0).unwrap_or(16.0 * GIB)
}

const GIB: f64 = (1u64 << 30) as f64;

/// A refusal when `scene`'s culture needs more memory than this machine has: the key and a
/// message giving the memory needed.
pub fn check(scene: &Scene) -> Option<(Dominant, String)> {
    let e = estimate(scene);
    let have = machine_bytes();
    (e.bytes > have).then(|| {
        (
            e.key,
            format!(
                "this culture ({:.0}×{:.0} µm dish, {} µm sites, {} cells/mm²) needs at least \
                 {:.1} GiB of memory, more than the {:.1} GiB this machine has",
                scene.dish.size_um,
                scene.dish.size_um,
                scene.dish.site_um,
                scene.plating.density_per_mm2,
                e.bytes / GIB,
                have / GIB
            ),
        )
    })
}

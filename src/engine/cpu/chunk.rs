//! The block loop of `integrate` (see `integrate.rs`): one chunk of neurons, block by block, a
//! noise pass (Threefry + Box–Muller per neuron, branch-free) and the neuron update
//! (`neuron.rs`), compiled in copies for the vector units found at run time ([`Simd`]); every
//! copy performs the same IEEE operations in the same order (no fused multiply-add), so all
//! give the same bits. Also the block draw of a step pair's noise that `ahead` shares.

use super::NeuronSoa;
use super::marks::RingMarks;
use super::neuron::{Lanes, by_model};
use crate::engine::{SimParams, StepParams, rng};

/// Neurons per block of the noise pass (kept on the stack, in L1).
pub(super) const BLOCK: usize = 256;

/// How a step gets its noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum NoiseMode<'a> {
    /// Draw the pair, use the even half, keep the odd half.
    Even,
    /// Use the odd half kept at the previous step.
    OddCached,
    /// Draw the pair and use the odd half (after a restore at an odd step).
    OddFresh,
    /// This step's scaled noise for every cell, drawn ahead by `ahead::draw_pair`.
    Given(&'a [f32]),
}

/// Which compiled copy of the chunk loop (and of `ahead`'s noise draw) runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Simd {
    Generic,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Simd {
    /// Every copy this CPU can run, widest first.
    pub(super) fn supported() -> Vec<Simd> {
        let mut v = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx512bw")
                && std::is_x86_feature_detected!("avx512vl")
                && std::is_x86_feature_detected!("avx512dq")
            {
                v.push(Simd::Avx512);
            }
            if std::is_x86_feature_detected!("avx2") {
                v.push(Simd::Avx2);
            }
        }
        v.push(Simd::Generic);
        v
    }

    /// The widest copy this CPU runs, found once per process (every step asks).
    pub(super) fn best() -> Simd {
        static BEST: std::sync::OnceLock<Simd> = std::sync::OnceLock::new();
        *BEST.get_or_init(|| Simd::supported()[0])
    }
}

/// What every chunk of one `integrate` step shares.
pub(super) struct StepCtx<'a> {
    pub(super) simd: Simd,
    pub(super) sim: &'a SimParams,
    pub(super) stp: &'a StepParams,
    pub(super) p: &'a NeuronSoa,
    pub(super) key: (u32, u32),
    pub(super) t: u32,
    pub(super) mode: NoiseMode<'a>,
    /// Integrate the adaptation and NMDA-like currents (see `IntegrateWork::slow_live`).
    pub(super) slow: bool,
    /// The ring's marks and this step's slot: an unmarked block's ring cells are all 0 and are
    /// neither read nor cleared (see `marks`).
    pub(super) marks: Option<(&'a RingMarks, usize)>,
}

/// One chunk of neurons: `first` and the chunk's slices of state, this step's ring slots and
/// direct input, and workspace.
///
/// The fields repeat `neuron::Lanes`'s on purpose: a `Chunk` holding a `Lanes`, sliced per
/// block through a method, made the compiled update loop 20–25 % slower (measured 2026-12-15,
/// `bench` at 2 989 and 100 209 neurons and on the peer network).
pub(super) struct Chunk<'a> {
    pub(super) first: usize,
    pub(super) v: &'a mut [f32],
    pub(super) u: &'a mut [f32],
    pub(super) adapt: &'a mut [f32],
    pub(super) nmda: &'a mut [f32],
    pub(super) ring_e: &'a mut [i32],
    pub(super) ring_i: &'a mut [i32],
    pub(super) direct: &'a mut [i32],
    pub(super) flags: &'a mut [u8],
    pub(super) odd: &'a mut [f32],
}

impl<'a> Chunk<'a> {
    /// The first `mid` neurons and the rest.
    pub(super) fn split_at(self, mid: usize) -> (Chunk<'a>, Chunk<'a>) {
        let (v0, v1) = self.v.split_at_mut(mid);
        let (u0, u1) = self.u.split_at_mut(mid);
        let (a0, a1) = self.adapt.split_at_mut(mid);
        let (m0, m1) = self.nmda.split_at_mut(mid);
        let (e0, e1) = self.ring_e.split_at_mut(mid);
        let (i0, i1) = self.ring_i.split_at_mut(mid);
        let (d0, d1) = self.direct.split_at_mut(mid);
        let (f0, f1) = self.flags.split_at_mut(mid);
        let (n0, n1) = self.odd.split_at_mut(mid);
        (
            Chunk {
                first: self.first,
                v: v0,
                u: u0,
                adapt: a0,
                nmda: m0,
                ring_e: e0,
                ring_i: i0,
                direct: d0,
                flags: f0,
                odd: n0,
            },
            Chunk {
                first: self.first + mid,
                v: v1,
                u: u1,
                adapt: a1,
                nmda: m1,
                ring_e: e1,
                ring_i: i1,
                direct: d1,
                flags: f1,
                odd: n1,
            },
        )
    }
}

/// Integrate one chunk of neurons on the copy `ctx.simd` names; every copy performs the same
/// IEEE operations in the same order (no fused multiply-add), so all give the same bits.
pub(super) fn integrate_chunk(ctx: &StepCtx, c: Chunk) {
    match ctx.simd {
        // SAFETY: `Simd::supported` lists these copies only where their features were detected.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512 => unsafe { chunk_avx512(ctx, c) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => unsafe { chunk_avx2(ctx, c) },
        Simd::Generic => chunk_generic(ctx, c),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq")]
fn chunk_avx512(ctx: &StepCtx, c: Chunk) {
    chunk_generic(ctx, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_avx2(ctx: &StepCtx, c: Chunk) {
    chunk_generic(ctx, c)
}

/// The chunk loop: a noise pass (Threefry + Box–Muller per neuron, branch-free), then the
/// neuron update; both vectorise.
#[inline(always)]
fn chunk_generic(ctx: &StepCtx, c: Chunk) {
    let StepCtx {
        sim,
        stp,
        p,
        key,
        t,
        mode,
        slow,
        marks,
        ..
    } = *ctx;
    let Chunk {
        first,
        v,
        u,
        adapt,
        nmda,
        ring_e,
        ring_i,
        direct,
        flags,
        odd,
    } = c;
    let len = v.len();
    let mut noise = [0f32; BLOCK];
    let mut start = 0;
    while start < len {
        let m = BLOCK.min(len - start);
        let g = first + start;
        let ns = &p.noise_scale[g..g + m];
        let odd = &mut odd[start..start + m];
        if let NoiseMode::Given(given) = mode {
            // The helper thread wrote these values, so they sit in its core's cache: ask for
            // the next block's now, so their transfer overlaps this block's work.
            prefetch(&given[(g + m).min(given.len())..(g + 2 * m).min(given.len())]);
        }
        // ns·z; with ns = 0 this adds ±0 to an input that is never −0, which leaves it as the
        // shader's `if (noise_scale != 0)` does.
        match mode {
            NoiseMode::Even => draw_block(key, t >> 1, g, ns, &mut noise[..m], odd),
            NoiseMode::OddCached => noise[..m].copy_from_slice(odd),
            NoiseMode::OddFresh => {
                for k in 0..m {
                    let (_, o) = rng::normal_pair(key, (g + k) as u32, t >> 1);
                    noise[k] = ns[k] * o;
                }
            }
            NoiseMode::Given(_) => {}
        }
        // A block whose ring cells `deliver` did not mark reads them as the zeros they are,
        // without touching the ring (`RING = false`: the same operations on the same values).
        let ring = !marks.is_some_and(|(marks, slot)| marks.clean(slot, g, m));
        let lanes = Lanes {
            v: &mut v[start..start + m],
            u: &mut u[start..start + m],
            adapt: &mut adapt[start..start + m],
            nmda: &mut nmda[start..start + m],
            ring_e: &mut ring_e[start..start + m],
            ring_i: &mut ring_i[start..start + m],
            direct: &mut direct[start..start + m],
            flags: &mut flags[start..start + m],
        };
        let stim = stp.stimulated != 0;
        let nz = match mode {
            NoiseMode::Given(given) => &given[g..g + m],
            _ => &noise[..m],
        };
        /// `by_model` monomorphised for the block's (stimulation, bias, slow currents, ring).
        macro_rules! update {
            ($($s:literal $b:literal $w:literal $r:literal),*) => {
                match (stim, p.any_bias, slow, ring) {
                    $(($s, $b, $w, $r) => by_model::<$s, $b, $w, $r>(sim, stp, p, g, nz, lanes),)*
                }
            };
        }
        update!(
            false false false false, false false false true, false false true false,
            false false true true, false true false false, false true false true,
            false true true false, false true true true, true false false false,
            true false false true, true false true false, true false true true,
            true true false false, true true false true, true true true false,
            true true true true
        );
        start += m;
    }
}

/// Ask for the cache lines of `x` (a hint: no effect on any value).
#[inline(always)]
fn prefetch(x: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    for line in x.chunks(16) {
        // SAFETY: a prefetch reads nothing and faults on no address; this one is in bounds.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                line.as_ptr() as *const i8
            )
        };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}

/// One block of a step pair's noise, scaled by the cells' SDs: `even[k]` and `odd[k]` for
/// neuron `g + k` at pair `pair` (steps 2·pair and 2·pair + 1), from one Box–Muller draw.
#[inline(always)]
pub(super) fn draw_block(
    key: (u32, u32),
    pair: u32,
    g: usize,
    ns: &[f32],
    even: &mut [f32],
    odd: &mut [f32],
) {
    let m = ns.len();
    // Two independent streams per iteration: the Threefry rounds are a chain of dependent
    // operations, and interleaving two chains keeps the vector units busy.
    let h = m / 2;
    let (n0, n1) = even[..2 * h].split_at_mut(h);
    let (o0, o1) = odd[..2 * h].split_at_mut(h);
    let (s0, s1) = ns[..2 * h].split_at(h);
    for k in 0..h {
        let (e, o) = rng::normal_pair(key, (g + k) as u32, pair);
        let (e2, o2) = rng::normal_pair(key, (g + h + k) as u32, pair);
        n0[k] = s0[k] * e;
        o0[k] = s0[k] * o;
        n1[k] = s1[k] * e2;
        o1[k] = s1[k] * o2;
    }
    if m % 2 == 1 {
        let i = m - 1;
        let (e, o) = rng::normal_pair(key, (g + i) as u32, pair);
        even[i] = ns[i] * e;
        odd[i] = ns[i] * o;
    }
}

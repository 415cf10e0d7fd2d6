//! Seeded random streams for building a culture. Every purpose (plasma map, plating, growth of
//! neuron i, ...) draws from its own ChaCha8 stream keyed by (seed, purpose, index), so the result
//! does not depend on the order or the thread in which the work is done, and is stable across
//! platforms and `rand` releases (ChaCha's output is specified).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Stream purposes (the top 16 bits of the ChaCha stream number).
pub const PLASMA: u64 = 1;
pub const PLATING: u64 = 2;
pub const GROWTH: u64 = 3;
pub const WEIGHTS: u64 = 4;
pub const CLUSTERS: u64 = 5;

/// The generator for `(seed, purpose, index)`.
pub fn rng(seed: u64, purpose: u64, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream((purpose << 48) | (index & ((1 << 48) - 1)));
    rng
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_differ_and_repeat() {
        let a: u64 = rng(1, GROWTH, 5).random();
        let b: u64 = rng(1, GROWTH, 5).random();
        let c: u64 = rng(1, GROWTH, 6).random();
        let d: u64 = rng(2, GROWTH, 5).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}

//! Which blocks of the delay ring's slots may hold synaptic input (the CPU engine's alone: the
//! shaders read every cell). `deliver` marks the block of every cell it adds to; `integrate`
//! reads and clears a marked block's ring cells and, for an unmarked one, whose cells are all 0,
//! reads zeros from a block of its own instead (the same values, so the same bits), leaving the
//! ring's memory untouched. In a sparse culture most blocks of a slot receive nothing: at
//! 100 000 and 1 M neurons of the paper's culture 81 % of the 256-cell blocks of a step's slot
//! are empty (README, "Benchmarks"), and reading and clearing a slot is about a quarter of the
//! bytes `integrate` moves per cell.
//!
//! The invariant: a block of a slot that is not marked has only zeros in both delay planes
//! (excitatory, inhibitory). Every writer keeps it: `deliver` marks before the step that reads
//! the slot; `integrate` leaves a slot all zero, and the engine then clears its marks; a restored
//! ring marks everything.

use std::sync::atomic::{AtomicU8, Ordering};

/// Cells per block (the chunk loop's noise block, so most of its blocks test one mark).
pub(super) const CELLS: usize = 256;

/// From this many neurons the engine keeps marks: below it the ring's slot fits the caches
/// and nearly every block of a busy culture is marked (the peer network at 4.5 Hz: 99 % of
/// them), so marking would only add a store to every synaptic event.
pub(crate) const MARKS_MIN: usize = 32_768;

/// One mark per (ring row, block of [`CELLS`] cells); a ring row is one plane's slot, the
/// excitatory plane's rows first (`deliver`'s rows).
#[derive(Debug, Default)]
pub(crate) struct RingMarks {
    slots: usize,
    /// log2 of the blocks per row, rounded up to a power of two, so that a mark's index is a
    /// shift and an or.
    shift: u32,
    marks: Vec<AtomicU8>,
}

impl RingMarks {
    /// Marks for the two delay planes of `slots` slots of `n` cells, none set (an all-zero
    /// ring).
    pub(crate) fn new(slots: usize, n: usize) -> RingMarks {
        let shift = n.div_ceil(CELLS).next_power_of_two().trailing_zeros();
        RingMarks {
            slots,
            shift,
            marks: (0..(2 * slots) << shift)
                .map(|_| AtomicU8::new(0))
                .collect(),
        }
    }

    /// `deliver` adds to cell `neuron` of ring row `row` (plane · slots + slot).
    #[inline(always)]
    pub(super) fn mark(&self, row: usize, neuron: usize) {
        let at = (row << self.shift) | (neuron / CELLS);
        // Relaxed: the threads that mark are joined before any thread reads the marks.
        self.marks[at].store(1, Ordering::Relaxed);
    }

    /// Whether every block of slot `slot` (both planes) holding a cell of `first..first + len`
    /// is unmarked, so that those cells are all 0.
    #[inline(always)]
    pub(super) fn clean(&self, slot: usize, first: usize, len: usize) -> bool {
        let (b0, b1) = (first / CELLS, (first + len.max(1) - 1) / CELLS);
        [slot, self.slots + slot].iter().all(|&row| {
            let at = row << self.shift;
            self.marks[at + b0..=at + b1]
                .iter()
                .all(|m| m.load(Ordering::Relaxed) == 0)
        })
    }

    /// Slot `slot` is all zero again (`integrate` has read it).
    pub(crate) fn clear_slot(&self, slot: usize) {
        for row in [slot, self.slots + slot] {
            for m in &self.marks[row << self.shift..(row + 1) << self.shift] {
                m.store(0, Ordering::Relaxed);
            }
        }
    }

    /// Every block may hold input (a ring restored from elsewhere).
    pub(crate) fn mark_all(&self) {
        for m in &self.marks {
            m.store(1, Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mark_covers_its_block_and_a_cleared_slot_none() {
        let m = RingMarks::new(4, 1000);
        assert_eq!(m.marks.len(), 2 * 4 * 4); // 4 blocks of 1000 cells, a power of two
        assert!(m.clean(2, 0, 1000));
        // Cell 600 of slot 2 in the inhibitory plane (row 4 + 2): the third block.
        m.mark(6, 600);
        assert!(!m.clean(2, 512, 256) && !m.clean(2, 700, 1) && !m.clean(2, 0, 1000));
        assert!(m.clean(2, 0, 512) && m.clean(2, 768, 232) && m.clean(1, 0, 1000));
        // A range that straddles blocks sees a mark in either.
        assert!(!m.clean(2, 500, 20));
        m.mark(1, 0);
        assert!(!m.clean(1, 0, 1) && m.clean(1, 256, 744));
        m.clear_slot(2);
        assert!(m.clean(2, 0, 1000) && !m.clean(1, 0, 1));
        m.mark_all();
        assert!((0..4).all(|s| !m.clean(s, 999, 1)));
    }
}

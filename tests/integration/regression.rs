//! Golden values of the default scene at seed 1. If plating or growth changes on purpose,
//! re-mint these with a commit message that says why; an unexplained change is a bug.

use culturesim::culture::stats::stats;

use crate::common::*;

#[test]
fn default_scene_seed_1_is_pinned() {
    let c = build(scene_with(&[])).culture;
    let st = stats(&c);
    let digest = {
        let mut h = crc32fast::Hasher::new();
        let pos = &c.cells.pos_um;
        for v in pos
            .iter()
            .map(|p| p.x)
            .chain(pos.iter().map(|p| p.y))
            .chain(c.synapses.weight.iter().copied())
        {
            h.update(&v.to_le_bytes());
        }
        for v in c.synapses.row_ptr.iter().chain(&c.synapses.target) {
            h.update(&v.to_le_bytes());
        }
        for v in &c.synapses.delay_ms {
            h.update(&v.to_le_bytes());
        }
        h.finalize()
    };
    let got = (
        st.cells_plated,
        st.cells_alive,
        st.excitatory,
        st.synapses,
        digest,
    );
    assert_eq!(got, GOLDEN, "default scene at seed 1 changed: {got:?}");
}

const GOLDEN: (u64, usize, usize, usize, u32) = (6278, 2951, 2328, 65276, 3644426032);

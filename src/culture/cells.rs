//! The cell table of a culture (`culturesim info --cells FILE.csv`): one CSV row per neuron, in
//! index order, the index the engines, `--spikes` and every other output use:
//!
//! ```text
//! neuron,x_um,y_um,type
//! 0,1034.2,87.61,exc
//! 1,1051.9,88.03,inh
//! ```
//!
//! `x_um`, `y_um`: the soma's position, µm from the top-left corner of the dish (x to the right,
//! y down), as the culture file stores it (f32, written as the shortest text that reads back as
//! the same value); `type`: `exc` (excitatory) or `inh` (inhibitory).

use std::io::Write;
use std::path::Path;

use super::{CellKind, Culture};

/// The header line of a cell table.
pub const CELLS_HEADER: &str = "neuron,x_um,y_um,type";

/// The type column of a cell.
pub fn type_name(kind: CellKind) -> &'static str {
    match kind {
        CellKind::Excitatory => "exc",
        CellKind::Inhibitory => "inh",
    }
}

/// Write the cell table of `culture` to `out`.
pub fn write_cells(culture: &Culture, out: &mut impl Write) -> std::io::Result<()> {
    writeln!(out, "{CELLS_HEADER}")?;
    let c = &culture.cells;
    for (i, (p, &k)) in c.pos_um.iter().zip(&c.kind).enumerate() {
        writeln!(out, "{i},{},{},{}", p.x, p.y, type_name(k))?;
    }
    Ok(())
}

/// Write the cell table of `culture` to the file `path`, atomically (a device or FIFO is
/// written through; see [`crate::files`]).
pub fn save_cells(culture: &Culture, path: &Path) -> std::io::Result<()> {
    crate::files::write_atomically(path, |w| write_cells(culture, w))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_follow_the_cells() {
        let mut c = Culture {
            seed: 0,
            scene_toml: String::new(),
            dish_um: 100.0,
            site_um: 10.0,
            cells_plated: 2,
            cells: Default::default(),
            synapses: Default::default(),
            array: crate::culture::ElectrodeArray {
                electrodes: Vec::new(),
                radius_um: 50.0,
                reference: None,
            },
        };
        c.cells.pos_um = vec![glam::Vec2::new(1.5, 2.25), glam::Vec2::new(99.0, 0.1)];
        c.cells.kind = vec![CellKind::Excitatory, CellKind::Inhibitory];
        let mut out = Vec::new();
        write_cells(&c, &mut out).unwrap();
        assert_eq!(
            String::from_utf8(out).unwrap(),
            "neuron,x_um,y_um,type\n0,1.5,2.25,exc\n1,99,0.1,inh\n"
        );
    }
}

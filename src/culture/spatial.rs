//! Uniform-grid spatial hash of cell positions (µm): cells are counting-sorted into square bins
//! so a disc query visits only the bins it overlaps, never all pairs.

use glam::Vec2;

/// Cells binned on a square grid of `bin_um` bins.
#[derive(Debug, Clone)]
pub struct SpatialHash {
    bin_um: f32,
    nx: usize,
    ny: usize,
    /// `start[b]..start[b + 1]` indexes `cells` for bin `b` (row-major).
    start: Vec<u32>,
    /// Cell indices sorted by bin.
    cells: Vec<u32>,
    /// Positions in bin order, for cache-friendly scans.
    pos: Vec<Vec2>,
}

impl SpatialHash {
    /// Bin `pos` with bins of `bin_um` over `[0, extent_um)²`; positions outside are clamped to
    /// the border bins.
    pub fn new(pos: &[Vec2], extent_um: f32, bin_um: f32) -> SpatialHash {
        let bin_um = bin_um.max(1e-3);
        let nx = ((extent_um / bin_um).ceil() as usize).clamp(1, 1 << 16);
        let ny = nx;
        let bin_of = |i: usize| -> usize {
            let bx = ((pos[i].x / bin_um) as isize).clamp(0, nx as isize - 1) as usize;
            let by = ((pos[i].y / bin_um) as isize).clamp(0, ny as isize - 1) as usize;
            by * nx + bx
        };
        let mut count = vec![0u32; nx * ny + 1];
        for i in 0..pos.len() {
            count[bin_of(i) + 1] += 1;
        }
        for b in 1..count.len() {
            count[b] += count[b - 1];
        }
        let start = count.clone();
        let mut fill = count;
        let mut cells = vec![0u32; pos.len()];
        for i in 0..pos.len() {
            let b = bin_of(i);
            cells[fill[b] as usize] = i as u32;
            fill[b] += 1;
        }
        let pos = cells.iter().map(|&c| pos[c as usize]).collect();
        SpatialHash {
            bin_um,
            nx,
            ny,
            start,
            cells,
            pos,
        }
    }

    /// Call `f(cell, distance²)` for every cell within `radius` of `centre`, bin by bin in a
    /// fixed order (so results are deterministic).
    #[inline]
    pub fn for_each_within(&self, centre: Vec2, radius: f32, mut f: impl FnMut(u32, f32)) {
        let (x, y) = (centre.x, centre.y);
        let r2 = radius * radius;
        let lo = |v: f32| (((v - radius) / self.bin_um).floor().max(0.0)) as usize;
        let hi = |v: f32, n: usize| {
            ((((v + radius) / self.bin_um).floor()) as isize).clamp(-1, n as isize - 1)
        };
        let (bx0, by0) = (lo(x), lo(y));
        let (bx1, by1) = (hi(x, self.nx), hi(y, self.ny));
        if bx1 < 0 || by1 < 0 {
            return;
        }
        for by in by0..=by1 as usize {
            let row = by * self.nx;
            let s = self.start[row + bx0.min(self.nx)] as usize;
            let e = self.start[row + bx1 as usize + 1] as usize;
            // Bins of one row are contiguous: scan them as one run.
            for k in s..e {
                // dx·dx + dy·dy, in that order: the distances growth and the pads were built on.
                let d2 = (self.pos[k] - centre).length_squared();
                if d2 <= r2 {
                    f(self.cells[k], d2);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_the_cells_in_the_disc() {
        let mut pos = Vec::new();
        for i in 0..50 {
            for j in 0..50 {
                pos.push(Vec2::new(i as f32 * 20.0 + 3.0, j as f32 * 20.0 + 7.0));
            }
        }
        let h = SpatialHash::new(&pos, 1000.0, 64.0);
        for &(qx, qy, r) in &[(500.0, 500.0, 90.0), (0.0, 0.0, 130.0), (999.0, 10.0, 41.0)] {
            let mut got = Vec::new();
            h.for_each_within(Vec2::new(qx, qy), r, |c, _| got.push(c));
            got.sort();
            let want: Vec<u32> = (0..pos.len() as u32)
                .filter(|&c| {
                    let (dx, dy) = (pos[c as usize].x - qx, pos[c as usize].y - qy);
                    dx * dx + dy * dy <= r * r
                })
                .collect();
            assert_eq!(got, want);
        }
    }
}

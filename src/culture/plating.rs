//! Plating: the adhesion probability map, which sites hold a cell, cell death, and the
//! excitatory/inhibitory assignment (the paper's "plating simulation").
//!
//! Coordinates are µm on the dish, origin at the top-left corner, x to the right, y down (the MEA
//! drawings' orientation). The site grid is `n × n` sites of `dish.site_um`, centred on the dish;
//! maps are row-major (`row · n + col`, row = y).

use std::path::{Path, PathBuf};

use glam::DVec2;
use rand::{Rng, RngExt};

use super::{CellKind, Cells, streams};
use crate::scene::{AdhesionSource, Clusters, Dish, Plating};

/// Adhesion probability per site, each in [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct AdhesionMap {
    /// Sites per side.
    pub n: usize,
    /// `n · n` probabilities, row-major.
    pub p: Vec<f32>,
}

/// Why plating failed (bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum PlatingError {
    #[error("plating.image: cannot read {}: {error}", path.display())]
    Image {
        path: PathBuf,
        error: image::ImageError,
    },
    #[error("plating.image: cannot read {}: the image is empty", path.display())]
    EmptyImage { path: PathBuf },
    #[error("plating.image: cannot read (none): adhesion = \"image\" needs plating.image")]
    NoImage,
    #[error(
        "plating.density_per_mm2: {density} cells/mm² is more than this adhesion map can hold: \
         the maximum is {max:.1} cells/mm² (only {usable} of {sites} sites have a non-zero \
         adhesion probability)"
    )]
    DensityTooHigh {
        density: f64,
        max: f64,
        usable: usize,
        sites: usize,
    },
}

/// Midpoint-displacement (diamond-square) plasma fractal of at least `n × n` points, resampled to
/// `n × n` sites and normalised to [0, 1]. Each octave's random displacement is the previous
/// one's times `roughness`.
pub fn plasma_map(n: usize, roughness: f64, rng: &mut impl Rng) -> AdhesionMap {
    if n == 0 {
        return AdhesionMap { n, p: Vec::new() };
    }
    let mut size = 2usize;
    while size + 1 < n {
        size *= 2;
    }
    let m = size + 1;
    let mut h = vec![0f64; m * m];
    let idx = |r: usize, c: usize| r * m + c;
    for (r, c) in [(0, 0), (0, size), (size, 0), (size, size)] {
        h[idx(r, c)] = rng.random::<f64>();
    }
    let mut amp = 0.5;
    let mut step = size;
    while step > 1 {
        let half = step / 2;
        // Diamond: the centre of each square from its four corners.
        for r in (half..m).step_by(step) {
            for c in (half..m).step_by(step) {
                let avg = (h[idx(r - half, c - half)]
                    + h[idx(r - half, c + half)]
                    + h[idx(r + half, c - half)]
                    + h[idx(r + half, c + half)])
                    / 4.0;
                h[idx(r, c)] = avg + amp * (2.0 * rng.random::<f64>() - 1.0);
            }
        }
        // Square: edge midpoints from their (up to four) neighbours.
        for r in (0..m).step_by(half) {
            let start = if (r / half).is_multiple_of(2) {
                half
            } else {
                0
            };
            for c in (start..m).step_by(step) {
                let mut sum = 0.0;
                let mut count = 0.0;
                if r >= half {
                    sum += h[idx(r - half, c)];
                    count += 1.0;
                }
                if r + half < m {
                    sum += h[idx(r + half, c)];
                    count += 1.0;
                }
                if c >= half {
                    sum += h[idx(r, c - half)];
                    count += 1.0;
                }
                if c + half < m {
                    sum += h[idx(r, c + half)];
                    count += 1.0;
                }
                h[idx(r, c)] = sum / count + amp * (2.0 * rng.random::<f64>() - 1.0);
            }
        }
        amp *= roughness;
        step = half;
    }
    // Resample the fractal's (m × m) to the site grid (n × n) by bilinear interpolation.
    let scale = if n > 1 {
        (m - 1) as f64 / (n - 1) as f64
    } else {
        0.0
    };
    let sample = |y: f64, x: f64| {
        let (r0, c0) = (y.floor() as usize, x.floor() as usize);
        let (r1, c1) = ((r0 + 1).min(m - 1), (c0 + 1).min(m - 1));
        let (fy, fx) = (y - r0 as f64, x - c0 as f64);
        let top = h[idx(r0, c0)] * (1.0 - fx) + h[idx(r0, c1)] * fx;
        let bottom = h[idx(r1, c0)] * (1.0 - fx) + h[idx(r1, c1)] * fx;
        top * (1.0 - fy) + bottom * fy
    };
    let mut p: Vec<f64> = (0..n * n)
        .map(|i| sample((i / n) as f64 * scale, (i % n) as f64 * scale))
        .collect();
    let (lo, hi) = p
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let range = hi - lo;
    for v in &mut p {
        *v = if range > 0.0 { (*v - lo) / range } else { 1.0 };
    }
    AdhesionMap {
        n,
        p: p.into_iter().map(|v| v as f32).collect(),
    }
}

/// The red channel of an image (0 → probability 0, 255 → 1), resampled to `n × n` sites (image
/// top = dish top).
pub fn image_map(path: &Path, n: usize) -> Result<AdhesionMap, PlatingError> {
    let err = |error: image::ImageError| PlatingError::Image {
        path: path.to_path_buf(),
        error,
    };
    let img = image::ImageReader::open(path)
        .map_err(|e| err(e.into()))?
        .with_guessed_format()
        .map_err(|e| err(e.into()))?
        .decode()
        .map_err(err)?
        .to_rgb8();
    if img.width() == 0 || img.height() == 0 {
        return Err(PlatingError::EmptyImage {
            path: path.to_path_buf(),
        });
    }
    let resized = image::imageops::resize(
        &img,
        n as u32,
        n as u32,
        image::imageops::FilterType::Triangle,
    );
    let p = resized.pixels().map(|px| px.0[0] as f32 / 255.0).collect();
    Ok(AdhesionMap { n, p })
}

/// The centres of `adhesion = "clusters"`, µm: a square grid of `round(size / spacing)` (at
/// least 1) points per side centred on the dish, each moved by a uniform offset in
/// [−jitter, jitter] along each axis. Row-major, y outer.
pub fn cluster_centres(dish: &Dish, clusters: &Clusters, rng: &mut impl Rng) -> Vec<DVec2> {
    let m = ((dish.size_um / clusters.spacing_um).round() as usize).max(1);
    let first = (dish.size_um - (m - 1) as f64 * clusters.spacing_um) / 2.0;
    let mut centres = Vec::with_capacity(m * m);
    for row in 0..m {
        for col in 0..m {
            let grid = DVec2::new(col as f64, row as f64) * clusters.spacing_um + first;
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            let jitter = (DVec2::new(u, v) * 2.0 - 1.0) * clusters.jitter_um;
            centres.push(grid + jitter);
        }
    }
    centres
}

/// `adhesion = "clusters"`: 1 at the sites whose centre lies within `radius_um` of a cluster
/// centre, 0 elsewhere. Each disc visits only the sites of its bounding box.
pub fn clusters_map(dish: &Dish, clusters: &Clusters, rng: &mut impl Rng) -> AdhesionMap {
    let n = dish.sites_per_side();
    let mut p = vec![0.0f32; n * n];
    let site = dish.site_um;
    let offset = (dish.size_um - n as f64 * site) / 2.0;
    let r = clusters.radius_um;
    // Sites whose centre (offset + (k + ½)·site) is within [lo, hi] along one axis.
    let span = |lo: f64, hi: f64| {
        let first = ((lo - offset) / site - 0.5).ceil().max(0.0) as usize;
        let last = ((hi - offset) / site - 0.5).floor().min(n as f64 - 1.0);
        (
            first,
            if last < 0.0 {
                None
            } else {
                Some(last as usize)
            },
        )
    };
    for c in cluster_centres(dish, clusters, rng) {
        let ((c0, c1), (r0, r1)) = (span(c.x - r, c.x + r), span(c.y - r, c.y + r));
        let (Some(c1), Some(r1)) = (c1, r1) else {
            continue;
        };
        for row in r0..=r1 {
            for col in c0..=c1 {
                let at = DVec2::new(col as f64 + 0.5, row as f64 + 0.5) * site + offset;
                if c.distance_squared(at) <= r * r {
                    p[row * n + col] = 1.0;
                }
            }
        }
    }
    AdhesionMap { n, p }
}

/// The adhesion map a scene asks for. `image_path` is `plating.image` resolved against the
/// scene's folder.
pub fn adhesion_map(
    dish: &Dish,
    plating: &Plating,
    image_path: Option<&Path>,
    seed: u64,
) -> Result<AdhesionMap, PlatingError> {
    let n = dish.sites_per_side();
    match (plating.adhesion, image_path) {
        (AdhesionSource::Image, Some(path)) => image_map(path, n),
        (AdhesionSource::Image, None) => Err(PlatingError::NoImage),
        (AdhesionSource::Plasma, _) => Ok(plasma_map(
            n,
            plating.roughness,
            &mut streams::rng(seed, streams::PLASMA, 0),
        )),
        (AdhesionSource::Clusters, _) => Ok(clusters_map(
            dish,
            &plating.clusters.unwrap_or_default(),
            &mut streams::rng(seed, streams::CLUSTERS, 0),
        )),
    }
}

/// Result of plating: the surviving cells and how many were plated.
#[derive(Debug, Clone)]
pub struct Plated {
    pub cells_plated: u64,
    pub cells: Cells,
}

/// Per-site occupancy probability min(1, k·map) with k chosen so the expected number of plated
/// cells is `target`; an error when the map cannot hold that many.
fn occupancy_scale(
    map: &AdhesionMap,
    target: f64,
    dish: &Dish,
    density: f64,
) -> Result<f64, PlatingError> {
    let usable = map.p.iter().filter(|&&v| v > 0.0).count();
    if target > usable as f64 {
        return Err(PlatingError::DensityTooHigh {
            density,
            max: usable as f64 / dish.area_mm2(),
            usable,
            sites: map.p.len(),
        });
    }
    let expected = |k: f64| -> f64 { map.p.iter().map(|&v| (k * v as f64).min(1.0)).sum() };
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while expected(hi) < target && hi < 1e12 {
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if expected(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(hi)
}

/// Plate the dish: occupy sites from the map and the density, let cells die with probability
/// 1 − survival, and make each survivor excitatory with probability `excitatory_fraction`. Each
/// cell sits at a uniformly random point inside its site. Cells are ordered by site (row-major).
pub fn plate(
    dish: &Dish,
    plating: &Plating,
    excitatory_fraction: f64,
    map: &AdhesionMap,
    seed: u64,
) -> Result<Plated, PlatingError> {
    let n = map.n;
    let target = plating.density_per_mm2 * dish.area_mm2();
    let k = occupancy_scale(map, target, dish, plating.density_per_mm2)?;
    let site = dish.site_um;
    let offset = (dish.size_um - n as f64 * site) / 2.0;
    let mut rng = streams::rng(seed, streams::PLATING, 0);
    let mut cells = Cells::default();
    let mut plated = 0u64;
    for (i, &m) in map.p.iter().enumerate() {
        let p = (k * m as f64).min(1.0);
        // Draw every number for every site so one site's outcome never shifts another's.
        let (u_occ, u_live, u_type): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
        let (u_x, u_y): (f64, f64) = (rng.random(), rng.random());
        if u_occ >= p {
            continue;
        }
        plated += 1;
        if u_live >= plating.survival {
            continue;
        }
        // Site corner plus the uniform offset inside it, in f64, rounded once to the stored f32.
        let site_index = DVec2::new((i % n) as f64, (i / n) as f64);
        let pos = offset + (site_index + DVec2::new(u_x, u_y)) * site;
        cells.pos_um.push(pos.as_vec2());
        cells.kind.push(if u_type < excitatory_fraction {
            CellKind::Excitatory
        } else {
            CellKind::Inhibitory
        });
    }
    Ok(Plated {
        cells_plated: plated,
        cells,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plasma_is_normalised_and_deterministic() {
        let a = plasma_map(83, 0.5, &mut streams::rng(7, streams::PLASMA, 0));
        let b = plasma_map(83, 0.5, &mut streams::rng(7, streams::PLASMA, 0));
        assert_eq!(a, b);
        assert_eq!(a.p.len(), 83 * 83);
        let lo = a.p.iter().cloned().fold(f32::INFINITY, f32::min);
        let hi = a.p.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        assert_eq!((lo, hi), (0.0, 1.0));
        let c = plasma_map(83, 0.5, &mut streams::rng(8, streams::PLASMA, 0));
        assert_ne!(a, c);
    }

    #[test]
    fn rougher_plasma_varies_more_between_neighbours() {
        let step_var = |r: f64| {
            let m = plasma_map(129, r, &mut streams::rng(3, streams::PLASMA, 0));
            let mut s = 0.0;
            for row in 0..129 {
                for col in 0..128 {
                    let d = (m.p[row * 129 + col] - m.p[row * 129 + col + 1]) as f64;
                    s += d * d;
                }
            }
            s
        };
        assert!(step_var(0.9) > 2.0 * step_var(0.3));
    }

    #[test]
    fn clusters_are_discs_around_jittered_grid_points() {
        let dish = Dish::default();
        let c = Clusters {
            radius_um: 300.0,
            spacing_um: 950.0,
            jitter_um: 80.0,
        };
        let centres = cluster_centres(&dish, &c, &mut streams::rng(4, streams::CLUSTERS, 0));
        // round(2500 / 950) = 3 per side, the grid centred: 300, 1250, 2200 µm.
        assert_eq!(centres.len(), 9);
        for (k, centre) in centres.iter().enumerate() {
            let grid = DVec2::new((k % 3) as f64, (k / 3) as f64) * 950.0 + 300.0;
            let d = *centre - grid;
            assert!(d.x.abs() <= 80.0 && d.y.abs() <= 80.0, "{k}: {d}");
        }
        let map = clusters_map(&dish, &c, &mut streams::rng(4, streams::CLUSTERS, 0));
        let n = map.n;
        let site = dish.site_um;
        let offset = (dish.size_um - n as f64 * site) / 2.0;
        let mut inside = 0;
        for (i, &v) in map.p.iter().enumerate() {
            let at = DVec2::new((i % n) as f64 + 0.5, (i / n) as f64 + 0.5) * site + offset;
            let near = centres
                .iter()
                .map(|c| c.distance(at))
                .fold(f64::MAX, f64::min);
            assert_eq!(v, if near <= 300.0 { 1.0 } else { 0.0 }, "site {i}");
            inside += (v > 0.0) as usize;
        }
        // Nine discs of 300 µm (none overlaps: the jitter leaves gaps of at least 190 µm) on
        // 30 µm sites: 9·π·300²/30² ≈ 2827 sites, up to the discretisation of their rims.
        assert!((inside as f64 - 2827.0).abs() < 60.0, "{inside}");
        let other = clusters_map(&dish, &c, &mut streams::rng(5, streams::CLUSTERS, 0));
        assert_ne!(map, other);
    }

    #[test]
    fn occupancy_hits_the_target() {
        let map = AdhesionMap {
            n: 10,
            p: (0..100).map(|i| (i % 10) as f32 / 9.0).collect(),
        };
        let dish = Dish::default();
        let k = occupancy_scale(&map, 40.0, &dish, 1.0).unwrap();
        let e: f64 = map.p.iter().map(|&v| (k * v as f64).min(1.0)).sum();
        assert!((e - 40.0).abs() < 1e-6);
        assert!(matches!(
            occupancy_scale(&map, 95.0, &dish, 1.0),
            Err(PlatingError::DensityTooHigh { usable: 90, .. })
        ));
    }
}

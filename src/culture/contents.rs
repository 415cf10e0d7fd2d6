//! Checks of a parsed culture against what `culturesim build` could have written: a culture
//! file whose checksum holds is still untrusted input (it may have been edited and
//! re-checksummed, or written by another tool), and every consumer — `info`'s statistics, the
//! engines, the LVM writer — indexes and allocates by these values. A file is valid when its
//! checksum holds *and* every field passes [`check`].
//!
//! Units: µm for positions and sizes, ms for delays.

use std::collections::HashSet;

use super::Culture;
use crate::limits::MAX_DELAY_MS;

/// Most sites per side a scene may ask for (`dish.size_um / dish.site_um`, see
/// `scene::validate`).
pub const MAX_SITES_PER_SIDE: u64 = 65_536;

/// One field of a culture that `build` could not have written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {detail}")]
pub struct Impossible {
    /// The field, as the culture file's layout names it (`dish_um`, `x_um[12]`, ...).
    pub field: String,
    pub detail: String,
}

fn fail(field: impl Into<String>, detail: String) -> Result<(), Impossible> {
    Err(Impossible {
        field: field.into(),
        detail,
    })
}

/// Finite and greater than zero (NaN is neither).
fn positive(x: f32) -> bool {
    x.is_finite() && x > 0.0
}

/// Is `name` an electrode name the LVM header and the scene keys can carry? (The rule the
/// array-file loader applies.)
pub fn valid_electrode_name(name: &str) -> bool {
    !name.is_empty() && name.is_ascii() && !name.contains(['\t', ',', '\r', '\n'])
}

/// The first field of `c` outside what `build` writes, if any.
pub fn check(c: &Culture) -> Result<(), Impossible> {
    let dish = c.dish_um;
    if !positive(dish) {
        return fail(
            "dish_um",
            format!("the dish size must be positive, got {dish}"),
        );
    }
    let site = c.site_um;
    if !(site > 0.0 && site <= dish) {
        return fail(
            "site_um",
            format!("the site size must be positive and at most the dish ({dish} µm), got {site}"),
        );
    }
    let sites = (dish as f64 / site as f64).floor() as u64;
    if sites > MAX_SITES_PER_SIDE {
        return fail(
            "site_um",
            format!("{sites} sites per side is more than the {MAX_SITES_PER_SIDE} supported"),
        );
    }
    // One cell per site at most: plating never places more.
    let max_plated = sites * sites;
    let n = c.cells.len() as u64;
    if c.cells_plated < n || c.cells_plated > max_plated {
        return fail(
            "cells_plated",
            format!(
                "{} is not between the {n} surviving cells and the {max_plated} sites of the dish",
                c.cells_plated
            ),
        );
    }
    let inside = |v: f32| (0.0..=dish).contains(&v);
    if let Some(i) = c
        .cells
        .pos_um
        .iter()
        .position(|p| !(inside(p.x) && inside(p.y)))
    {
        let p = c.cells.pos_um[i];
        return fail(
            format!("cell {i} position"),
            format!("({}, {}) µm lies outside the {dish} µm dish", p.x, p.y),
        );
    }
    let l = &c.array;
    if !positive(l.radius_um) {
        return fail(
            "radius_um",
            format!("the electrode radius must be positive, got {}", l.radius_um),
        );
    }
    if l.electrodes.is_empty() {
        return fail("electrodes", "a culture has at least one electrode".into());
    }
    let mut seen = HashSet::with_capacity(l.electrodes.len());
    for (i, e) in l.electrodes.iter().enumerate() {
        if !valid_electrode_name(&e.name) {
            return fail(
                format!("electrode {i} name"),
                format!(
                    "`{}` is not a non-empty ASCII name without tabs, commas or newlines",
                    e.name.escape_debug()
                ),
            );
        }
        if !seen.insert(e.name.as_str()) {
            return fail(
                format!("electrode {i} name"),
                format!("`{}` appears twice", e.name),
            );
        }
        if !(inside(e.pos_um.x) && inside(e.pos_um.y)) {
            return fail(
                format!("electrode {i} (`{}`) position", e.name),
                format!(
                    "({}, {}) µm lies outside the {dish} µm dish",
                    e.pos_um.x, e.pos_um.y
                ),
            );
        }
        if !positive(e.diameter_um) {
            return fail(
                format!("electrode {i} (`{}`) diameter_um", e.name),
                format!("must be positive, got {}", e.diameter_um),
            );
        }
    }
    let s = &c.synapses;
    if let Some(k) = s.delay_ms.iter().position(|&d| d as u32 > MAX_DELAY_MS) {
        return fail(
            format!("delay_ms[{k}]"),
            format!(
                "{} ms is more than the {MAX_DELAY_MS} ms the engines hold",
                s.delay_ms[k]
            ),
        );
    }
    Ok(())
}

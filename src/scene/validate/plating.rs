//! Validation of `[plating]`: survival, the plasma's roughness, and the keys of the adhesion
//! source in use (`image`, `[plating.clusters]`), which must not be set for another source.

use super::Checker;
use crate::scene::{AdhesionSource, Scene};

pub(super) fn check_plating(c: &mut Checker, s: &Scene) {
    let p = &s.plating;
    c.probability(&p.survival);
    if p.survival == 0.0 {
        c.fail(
            &p.survival,
            "0 kills every plated cell, so no culture is left to simulate: give the share that \
             survives, in (0, 1] (the paper's 0.475)"
                .into(),
        );
    }
    if c.finite(&p.roughness) && !(p.roughness > 0.0 && p.roughness <= 1.0) {
        c.fail(
            &p.roughness,
            format!("must be within (0, 1], got {}", p.roughness),
        );
    }
    let (adhesion, image, clusters) = (c.key(&p.adhesion), c.key(&p.image), c.key(&p.clusters));
    if p.adhesion == AdhesionSource::Image && p.image.is_none() {
        c.fail(
            &p.image,
            format!("{adhesion} = \"image\" needs {image} = \"FILE.png\""),
        );
    }
    // A key the map never reads would be silently ignored: say which key is missing.
    if p.adhesion != AdhesionSource::Image && p.image.is_some() {
        c.fail(
            &p.image,
            format!(
                "is set but {adhesion} is not \"image\": set {adhesion} = \"image\" to plate on \
                 it, or remove {image}"
            ),
        );
    }
    if let Some(k) = &p.clusters {
        if p.adhesion != AdhesionSource::Clusters {
            c.fail(
                &p.clusters,
                format!(
                    "is set but {adhesion} is not \"clusters\": set {adhesion} = \"clusters\" to \
                     plate on it, or remove [{clusters}]"
                ),
            );
        }
        let (site, size, spacing) = (
            c.key(&s.dish.site_um),
            c.key(&s.dish.size_um),
            c.key(&k.spacing_um),
        );
        let site_um = s.dish.site_um;
        if c.finite(&k.spacing_um)
            && !(k.spacing_um >= site_um && k.spacing_um <= s.dish.size_um.max(site_um))
        {
            c.fail(
                &k.spacing_um,
                format!(
                    "must be within [{site_um}, {}] µm ({site} to {size}), got {}",
                    s.dish.size_um, k.spacing_um
                ),
            );
        }
        if c.finite(&k.radius_um) && !(k.radius_um > 0.0 && k.radius_um <= k.spacing_um) {
            c.fail(
                &k.radius_um,
                format!(
                    "must be greater than 0 and at most {spacing} ({}) µm, got {}",
                    k.spacing_um, k.radius_um
                ),
            );
        }
        if c.finite(&k.jitter_um) && !(k.jitter_um >= 0.0 && k.jitter_um < k.spacing_um / 2.0) {
            c.fail(
                &k.jitter_um,
                format!(
                    "must be at least 0 and less than half {spacing} ({} µm), got {}",
                    k.spacing_um / 2.0,
                    k.jitter_um
                ),
            );
        }
    }
}

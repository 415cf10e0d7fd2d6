//! Validation of `[plating]`: survival, the plasma's roughness, and the keys of the adhesion
//! source in use (`image`, `[plating.clusters]`), which must not be set for another source.

use super::Checker;
use crate::scene::{AdhesionSource, Scene};

pub(super) fn check_plating(c: &mut Checker, s: &Scene) {
    let p = &s.plating;
    c.probability("plating.survival", p.survival);
    if p.survival == 0.0 {
        c.fail(
            "plating.survival",
            "0 kills every plated cell, so no culture is left to simulate: give the share that \
             survives, in (0, 1] (the paper's 0.475)"
                .into(),
        );
    }
    if c.finite("plating.roughness", p.roughness) && !(p.roughness > 0.0 && p.roughness <= 1.0) {
        c.fail(
            "plating.roughness",
            format!("must be within (0, 1], got {}", p.roughness),
        );
    }
    if p.adhesion == AdhesionSource::Image && p.image.is_none() {
        c.fail(
            "plating.image",
            "adhesion = \"image\" needs plating.image = \"FILE.png\"".into(),
        );
    }
    // A key the map never reads would be silently ignored: say which key is missing.
    if p.adhesion != AdhesionSource::Image && p.image.is_some() {
        c.fail(
            "plating.image",
            "is set but plating.adhesion is not \"image\": set plating.adhesion = \"image\" to \
             plate on it, or remove plating.image"
                .into(),
        );
    }
    if let Some(k) = &p.clusters {
        if p.adhesion != AdhesionSource::Clusters {
            c.fail(
                "plating.clusters",
                "is set but plating.adhesion is not \"clusters\": set plating.adhesion = \
                 \"clusters\" to plate on it, or remove [plating.clusters]"
                    .into(),
            );
        }
        let site = s.dish.site_um;
        if c.finite("plating.clusters.spacing_um", k.spacing_um)
            && !(k.spacing_um >= site && k.spacing_um <= s.dish.size_um.max(site))
        {
            c.fail(
                "plating.clusters.spacing_um",
                format!(
                    "must be within [{site}, {}] µm (dish.site_um to dish.size_um), got {}",
                    s.dish.size_um, k.spacing_um
                ),
            );
        }
        if c.finite("plating.clusters.radius_um", k.radius_um)
            && !(k.radius_um > 0.0 && k.radius_um <= k.spacing_um)
        {
            c.fail(
                "plating.clusters.radius_um",
                format!(
                    "must be greater than 0 and at most plating.clusters.spacing_um ({}) µm, \
                     got {}",
                    k.spacing_um, k.radius_um
                ),
            );
        }
        if c.finite("plating.clusters.jitter_um", k.jitter_um)
            && !(k.jitter_um >= 0.0 && k.jitter_um < k.spacing_um / 2.0)
        {
            c.fail(
                "plating.clusters.jitter_um",
                format!(
                    "must be at least 0 and less than half plating.clusters.spacing_um ({} µm), \
                     got {}",
                    k.spacing_um / 2.0,
                    k.jitter_um
                ),
            );
        }
    }
}

//! Validation of `[pharmacology]`: concentrations finite, not negative and at most the drug's
//! maximum; applications that start at or after 0 s (a start before it is in the past), with a
//! finite wash-in that is not negative, and, per drug, never overlapping the previous
//! application's wash-in. Keys are dotted like every other list key, so `--set` can reach them
//! and the loader finds their line: `pharmacology.applications.1.start_s`.

use super::{Checker, MAX_DURATION_S};
use crate::scene::{Drug, Pharmacology};

/// Every problem of the drugs in the bath, by key.
pub(super) fn check_pharmacology(c: &mut Checker, p: &Pharmacology) {
    for drug in Drug::ALL {
        concentration(c, drug, p.initial_key(drug));
    }
    let mut times_ok = vec![true; p.applications.len()];
    for (i, a) in p.applications.iter().enumerate() {
        concentration(c, a.drug, &a.concentration);
        if !c.finite(&a.start_s) {
            times_ok[i] = false;
        } else if a.start_s < 0.0 {
            let from_start = c.key(p.initial_key(a.drug));
            c.fail(
                &a.start_s,
                format!(
                    "{} s is in the past: a run starts at 0 s, and a drug there from the start \
                     is `{from_start}`",
                    a.start_s,
                ),
            );
            times_ok[i] = false;
        } else if a.start_s > MAX_DURATION_S {
            c.fail(
                &a.start_s,
                format!("must be at most {MAX_DURATION_S} s, got {}", a.start_s),
            );
            times_ok[i] = false;
        }
        if !(c.finite(&a.wash_in_s) && (0.0..=MAX_DURATION_S).contains(&a.wash_in_s)) {
            if a.wash_in_s.is_finite() {
                c.fail(
                    &a.wash_in_s,
                    format!(
                        "must be within [0, {MAX_DURATION_S}] s, got {}",
                        a.wash_in_s
                    ),
                );
            }
            times_ok[i] = false;
        }
    }
    // Per drug, in start order: each application starts once the previous one's wash-in ended.
    for drug in Drug::ALL {
        let apps: Vec<_> = p
            .applications_of(drug)
            .into_iter()
            .filter(|&(i, _)| times_ok[i])
            .collect();
        for pair in apps.windows(2) {
            let ((j, prev), (_, cur)) = (pair[0], pair[1]);
            let end = prev.start_s + prev.wash_in_s;
            if cur.start_s == prev.start_s {
                c.fail(
                    &cur.start_s,
                    format!(
                        "this {drug} application starts at {} s, as application {j} does: one \
                         drug takes one application at a time (give the concentration it should \
                         reach in one of them, or start this one later than {end} s)",
                        cur.start_s
                    ),
                );
            } else if cur.start_s < end {
                c.fail(
                    &cur.start_s,
                    format!(
                        "this {drug} application at {} s overlaps application {j}, whose \
                         wash-in runs from {} s to {end} s: the applications of one drug must not \
                         overlap (start this one at {end} s or later)",
                        cur.start_s, prev.start_s
                    ),
                );
            }
        }
    }
}

/// A concentration of `drug`, in its unit.
fn concentration(c: &mut Checker, drug: Drug, v: &f64) {
    let max = drug.max_concentration();
    let unit = drug.unit();
    if !c.finite(v) {
        return;
    }
    if *v < 0.0 {
        c.fail(
            v,
            format!("a concentration must not be negative, got {v} {unit}"),
        );
    } else if *v > max {
        c.fail(
            v,
            format!("{v} {unit} of {drug} is more than the {max} {unit} a scene may give"),
        );
    }
}

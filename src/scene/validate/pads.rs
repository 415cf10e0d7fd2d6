//! Validation of listed pad names against the built-in electrode array (MCS 60MEA200/30): each
//! stimulus epoch's and template's listed pads name an electrode, the reference electrode exists
//! and no epoch stimulates it. Checked when the scene loads, so the errors carry key and line.

use super::Checker;
use crate::scene::{PadSet, Scene};

/// Every listed pad of the stimulus epochs and the templates names an electrode of the built-in
/// array; the reference is in it and stimulated by no epoch.
pub(super) fn check_pad_names(c: &mut Checker, s: &Scene) {
    let names = crate::scene::mcs60_names();
    let index_of = |name: &str| names.iter().position(|n| n == name);
    let reference_name = &s.electrodes.reference;
    let reference = match reference_name.is_empty() {
        true => None,
        false => match index_of(reference_name) {
            Some(i) => Some(i),
            None => {
                c.fail(
                    reference_name,
                    format!("no electrode named `{reference_name}` in the array"),
                );
                return;
            }
        },
    };
    let reference_key = c.key(reference_name);
    let lists = s
        .stimulus
        .epochs
        .iter()
        .map(|e| (&e.pads, true))
        .chain(s.control.templates.iter().map(|t| (&t.pads, false)));
    for (pads, stimulated) in lists {
        let PadSet::List(names) = pads else { continue };
        for name in names {
            match index_of(name) {
                None => c.fail(pads, format!("no electrode named `{name}` in the array")),
                Some(i) if stimulated && Some(i) == reference => c.fail(
                    pads,
                    format!(
                        "`{name}` is the reference electrode ({reference_key}), which stimulates \
                         nothing: leave it out"
                    ),
                ),
                Some(_) => {}
            }
        }
    }
}

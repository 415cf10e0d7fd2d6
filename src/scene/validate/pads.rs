//! Validation of listed pad names against the built-in electrode array (MCS 60MEA200/30): each
//! stimulus epoch's and template's listed pads name an electrode, the reference electrode exists
//! and no epoch stimulates it. Checked when the scene loads, so the errors carry key and line.

use super::Checker;
use crate::scene::{PadSet, Scene};

/// Every listed pad of the stimulus epochs and the templates names an electrode of the built-in
/// array; the reference is in it and stimulated by no epoch.
pub(super) fn check_pad_names(c: &mut Checker, s: &Scene) {
    let array = match crate::culture::ElectrodeArray::from_scene(&s.dish, &s.electrodes, None) {
        Ok(l) => l,
        Err(crate::culture::ArrayError::Reference(name)) => {
            c.fail(
                &s.electrodes.reference,
                format!("no electrode named `{name}` in the array"),
            );
            return;
        }
        Err(_) => return,
    };
    let reference = c.key(&s.electrodes.reference);
    let lists = s
        .stimulus
        .epochs
        .iter()
        .map(|e| (&e.pads, true))
        .chain(s.control.templates.iter().map(|t| (&t.pads, false)));
    for (pads, stimulated) in lists {
        let PadSet::List(names) = pads else { continue };
        for name in names {
            match array.index_of(name) {
                None => c.fail(pads, format!("no electrode named `{name}` in the array")),
                Some(i) if stimulated && Some(i) == array.reference => c.fail(
                    pads,
                    format!(
                        "`{name}` is the reference electrode ({reference}), which stimulates \
                         nothing: leave it out"
                    ),
                ),
                Some(_) => {}
            }
        }
    }
}

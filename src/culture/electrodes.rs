//! The electrode array: pad names, positions (µm, dish coordinates: origin top-left, x right,
//! y down), diameters and the sensing/stimulation radius.
//!
//! Default array MCS 60MEA200/30: an 8×8 grid without its corners, 200 µm pitch, 30 µm pads,
//! named column-then-row (`23` = column 2, row 3), in name order 12–17, 21–28, …, 82–87, centred
//! on the dish. Electrode 15 is the internal reference of iR arrays (Multi Channel Systems,
//! *60MEA200/30iR-Ti* data sheet and the MEA manual). Other arrays load from a TOML file of
//! `[[electrode]]` tables (`name`, `x_um`, `y_um` relative to the dish centre).

use std::path::{Path, PathBuf};

use glam::{DVec2, Vec2};
use serde::Deserialize;

use crate::scene::{ArrayKind, Dish, Electrodes, PadSet};

/// Most pads a array file may list: above the largest arrays made (MaxWell's 26 400), and low
/// enough that the per-pad work of `info` and the backend stays bounded.
pub const MAX_ELECTRODES: usize = 65_536;

/// One pad.
#[derive(Debug, Clone, PartialEq)]
pub struct Electrode {
    pub name: String,
    /// Centre, µm in dish coordinates (f32, as the culture file stores it).
    pub pos_um: Vec2,
    pub diameter_um: f32,
}

/// The array as used by a culture.
#[derive(Debug, Clone, PartialEq)]
pub struct ElectrodeArray {
    pub electrodes: Vec<Electrode>,
    /// Sensing and stimulation radius around each pad centre, µm.
    pub radius_um: f32,
    /// Index of the reference electrode (a flat channel), if any.
    pub reference: Option<usize>,
}

/// Why an array could not be made (bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum ArrayError {
    #[error("electrodes.file: cannot read (none): array = \"file\" needs electrodes.file")]
    NoFile,
    #[error("electrodes.file: cannot read {}: {error}", path.display())]
    File {
        path: PathBuf,
        error: ArrayFileError,
    },
    #[error("electrodes.reference: no electrode named `{0}` in the array")]
    Reference(String),
    #[error("{key}: no electrode named `{name}` in the array")]
    UnknownPad { key: String, name: String },
    #[error(
        "{key}: `{name}` is the reference electrode (electrodes.reference), which stimulates \
         nothing: leave it out"
    )]
    ReferenceStimulated { key: String, name: String },
}

/// What is wrong with a array file.
#[derive(Debug, thiserror::Error)]
pub enum ArrayFileError {
    #[error(transparent)]
    Read(#[from] crate::files::input::InputError),
    #[error(transparent)]
    Toml(#[from] toml::de::Error),
    #[error("{0} [[electrode]] entries, more than the {MAX_ELECTRODES} supported")]
    TooMany(usize),
    #[error("no [[electrode]] entries")]
    NoElectrodes,
    #[error("electrode {index} (`{name}`): coordinates and diameter must be finite, diameter > 0")]
    BadNumbers { index: usize, name: String },
    #[error("electrode {index}: the name must be non-empty ASCII without tabs, commas or newlines")]
    BadName { index: usize },
    #[error("electrode name `{0}` appears twice")]
    DuplicateName(String),
    #[error("electrode `{name}` at ({x_um}, {y_um}) µm from the centre lies outside the dish")]
    OutsideDish { name: String, x_um: f64, y_um: f64 },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArrayFile {
    electrode: Vec<ArrayFileEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArrayFileEntry {
    name: String,
    x_um: f64,
    y_um: f64,
    diameter_um: Option<f64>,
}

pub use crate::scene::mcs60_names;

impl ElectrodeArray {
    /// The array a scene describes; `file` is `electrodes.file` resolved against the scene's
    /// folder.
    pub fn from_scene(
        dish: &Dish,
        e: &Electrodes,
        file: Option<&Path>,
    ) -> Result<ElectrodeArray, ArrayError> {
        let centre = dish.size_um / 2.0;
        let electrodes = match (e.array, file) {
            (ArrayKind::Mcs60mea200, _) => mcs60_names()
                .into_iter()
                .map(|name| {
                    let b = name.as_bytes();
                    let grid = DVec2::new((b[0] - b'0') as f64, (b[1] - b'0') as f64);
                    // Column/row 4.5 is the grid's centre, placed at the dish's centre.
                    let pos = centre + (grid - 4.5) * e.pitch_um;
                    Electrode {
                        pos_um: pos.as_vec2(),
                        diameter_um: e.diameter_um as f32,
                        name,
                    }
                })
                .collect(),
            (ArrayKind::File, None) => return Err(ArrayError::NoFile),
            (ArrayKind::File, Some(path)) => load_array_file(path, dish, e)?,
        };
        let reference = if e.reference.is_empty() {
            None
        } else {
            Some(
                electrodes
                    .iter()
                    .position(|el| el.name == e.reference)
                    .ok_or_else(|| ArrayError::Reference(e.reference.clone()))?,
            )
        };
        Ok(ElectrodeArray {
            electrodes,
            radius_um: e.radius_um as f32,
            reference,
        })
    }

    /// Index of the electrode with this name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.electrodes.iter().position(|e| e.name == name)
    }

    /// Horizontal centre of the array, µm.
    fn centre_x(&self) -> f32 {
        let (lo, hi) = self
            .electrodes
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), e| {
                (lo.min(e.pos_um.x), hi.max(e.pos_um.x))
            });
        (lo + hi) / 2.0
    }

    /// Indices of the pads in a pad set: `left` = pads left of the array's centre (columns 1–4 of
    /// the MCS grid), `right` likewise, `all`, `none`, or named pads. The reference electrode is
    /// never stimulated. `key` names the scene key in errors.
    pub fn pads(&self, set: &PadSet, key: &str) -> Result<Vec<usize>, ArrayError> {
        let cx = self.centre_x();
        let keep = |i: usize| Some(i) != self.reference;
        let idx: Vec<usize> = match set {
            PadSet::Named(n) if n == "none" => Vec::new(),
            PadSet::Named(n) if n == "all" => {
                (0..self.electrodes.len()).filter(|&i| keep(i)).collect()
            }
            PadSet::Named(n) if n == "left" => (0..self.electrodes.len())
                .filter(|&i| keep(i) && self.electrodes[i].pos_um.x < cx)
                .collect(),
            PadSet::Named(n) if n == "right" => (0..self.electrodes.len())
                .filter(|&i| keep(i) && self.electrodes[i].pos_um.x > cx)
                .collect(),
            PadSet::Named(n) => {
                return Err(ArrayError::UnknownPad {
                    key: key.to_string(),
                    name: n.clone(),
                });
            }
            PadSet::List(names) => names
                .iter()
                .map(|n| {
                    self.index_of(n).ok_or_else(|| ArrayError::UnknownPad {
                        key: key.to_string(),
                        name: n.clone(),
                    })
                })
                .collect::<Result<_, _>>()?,
        };
        Ok(idx)
    }
}

fn load_array_file(path: &Path, dish: &Dish, e: &Electrodes) -> Result<Vec<Electrode>, ArrayError> {
    let err = |error: ArrayFileError| ArrayError::File {
        path: path.to_path_buf(),
        error,
    };
    let text = crate::files::input::read_text(path, "array file").map_err(|x| err(x.into()))?;
    let file: ArrayFile = toml::from_str(&text).map_err(|x| err(x.into()))?;
    if file.electrode.is_empty() {
        return Err(err(ArrayFileError::NoElectrodes));
    }
    if file.electrode.len() > MAX_ELECTRODES {
        return Err(err(ArrayFileError::TooMany(file.electrode.len())));
    }
    let centre = dish.size_um / 2.0;
    let mut names = std::collections::HashSet::with_capacity(file.electrode.len());
    let mut out: Vec<Electrode> = Vec::with_capacity(file.electrode.len());
    for (i, el) in file.electrode.into_iter().enumerate() {
        let d = el.diameter_um.unwrap_or(e.diameter_um);
        if !(el.x_um.is_finite() && el.y_um.is_finite() && d.is_finite() && d > 0.0) {
            return Err(err(ArrayFileError::BadNumbers {
                index: i,
                name: el.name,
            }));
        }
        if !super::contents::valid_electrode_name(&el.name) {
            return Err(err(ArrayFileError::BadName { index: i }));
        }
        // A set, not a scan of `out`: a array file of many pads must not take quadratic time.
        if !names.insert(el.name.clone()) {
            return Err(err(ArrayFileError::DuplicateName(el.name)));
        }
        let pos = centre + DVec2::new(el.x_um, el.y_um);
        let inside = |v: f64| (0.0..=dish.size_um).contains(&v);
        if !inside(pos.x) || !inside(pos.y) {
            return Err(err(ArrayFileError::OutsideDish {
                name: el.name,
                x_um: el.x_um,
                y_um: el.y_um,
            }));
        }
        out.push(Electrode {
            name: el.name,
            pos_um: pos.as_vec2(),
            diameter_um: d as f32,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcs_array_matches_the_reference_table() {
        let l = ElectrodeArray::from_scene(&Dish::default(), &Electrodes::default(), None).unwrap();
        assert_eq!(l.electrodes.len(), 60);
        assert_eq!(l.electrodes[0].name, "12");
        assert_eq!(l.electrodes[59].name, "87");
        // 23 = column 2, row 3: centred x = 200 - 700, y = 400 - 700.
        let e = &l.electrodes[l.index_of("23").unwrap()];
        assert_eq!((e.pos_um.x - 1250.0, e.pos_um.y - 1250.0), (-500.0, -300.0));
        assert_eq!(l.reference, l.index_of("15"));
        let left = l.pads(&PadSet::Named("left".into()), "k").unwrap();
        let right = l.pads(&PadSet::Named("right".into()), "k").unwrap();
        // 30 pads per half; the reference (15) is on the left and never stimulated.
        assert_eq!((left.len(), right.len()), (29, 30));
        assert!(
            left.iter()
                .all(|&i| l.electrodes[i].name.as_bytes()[0] <= b'4')
        );
        assert!(l.pads(&PadSet::List(vec!["99".into()]), "k").is_err());
    }
}

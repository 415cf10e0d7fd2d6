//! The culture: where the cells sit on the dish, what type each is, how they are wired (CSR),
//! and the electrode array under them — everything the engines start from.
//!
//! [`build`] runs plating then growth for a scene; [`mod@file`] saves and loads the binary culture
//! file; [`stats`] computes what `culturesim info` prints; [`cells`] writes its cell table
//! (`info --cells`); `crate::io::plot::map` draws it.

pub mod cells;
pub mod contents;
pub mod electrodes;
pub mod file;
pub mod growth;
pub mod plating;
pub mod spatial;
pub mod stats;
pub mod streams;

use std::time::Instant;

use glam::Vec2;

pub use electrodes::{ArrayError, Electrode, ElectrodeArray};
pub use growth::{Csr, GrowthError};
pub use plating::{AdhesionMap, PlatingError};

use crate::scene::{LoadedScene, PadSet};

/// Excitatory or inhibitory (Dale's law: the sign of every outgoing weight).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum CellKind {
    Excitatory = 0,
    Inhibitory = 1,
}

/// The surviving cells, one entry per cell in each field.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cells {
    /// Soma positions, µm in dish coordinates (origin top-left, x right, y down). f32, as the
    /// culture file stores them.
    pub pos_um: Vec<Vec2>,
    pub kind: Vec<CellKind>,
}

impl Cells {
    pub fn len(&self) -> usize {
        self.kind.len()
    }

    pub fn is_empty(&self) -> bool {
        self.kind.is_empty()
    }

    pub fn excitatory(&self) -> usize {
        self.kind
            .iter()
            .filter(|&&k| k == CellKind::Excitatory)
            .count()
    }
}

/// A built culture.
#[derive(Debug, Clone, PartialEq)]
pub struct Culture {
    /// The seed it was built with.
    pub seed: u64,
    /// The scene it was built from, every key written out (TOML).
    pub scene_toml: String,
    /// Dish side, µm.
    pub dish_um: f32,
    /// Site side, µm.
    pub site_um: f32,
    /// Cells plated before cell death.
    pub cells_plated: u64,
    pub cells: Cells,
    pub synapses: Csr,
    /// The electrode array under it.
    pub array: ElectrodeArray,
}

/// Why a culture could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Plating(#[from] PlatingError),
    #[error(transparent)]
    Growth(#[from] GrowthError),
    #[error(transparent)]
    Array(#[from] ArrayError),
    #[error("{key}: {message}")]
    Memory { key: String, message: String },
    /// An array error with where the scene writes the key it is about.
    #[error("{location}: {error}")]
    Located {
        location: String,
        error: Box<ArrayError>,
    },
}

impl BuildError {
    /// `error`, with the scene file's line of `key` where the scene writes it.
    fn array_at(loaded: &LoadedScene, key: &str, error: ArrayError) -> BuildError {
        match loaded.locate(key) {
            Some(location) => BuildError::Located {
                location,
                error: Box::new(error),
            },
            None => BuildError::Array(error),
        }
    }
}

/// A culture with what was made on the way (the adhesion map, for `--map`) and timings.
#[derive(Debug, Clone)]
pub struct Built {
    pub culture: Culture,
    pub map: AdhesionMap,
    pub plating_seconds: f64,
    pub growth_seconds: f64,
}

/// The electrode array a scene describes (a array file resolved against the scene's folder).
pub fn array_for(loaded: &LoadedScene) -> Result<ElectrodeArray, ArrayError> {
    let e = &loaded.scene.electrodes;
    ElectrodeArray::from_scene(
        &loaded.scene.dish,
        e,
        e.file.as_deref().map(|f| loaded.resolve(f)).as_deref(),
    )
}

/// Plating alone: the scene's adhesion map and the surviving cells.
pub fn plate_scene(loaded: &LoadedScene) -> Result<(AdhesionMap, plating::Plated), PlatingError> {
    let scene = &loaded.scene;
    let seed = scene.run.seed;
    let image = scene.plating.image.as_deref().map(|f| loaded.resolve(f));
    let map = plating::adhesion_map(&scene.dish, &scene.plating, image.as_deref(), seed)?;
    let plated = plating::plate(
        &scene.dish,
        &scene.plating,
        scene.neurons.excitatory_fraction,
        &map,
        seed,
    )?;
    Ok((map, plated))
}

/// Plate and grow the culture a scene describes (seed `scene.run.seed`).
pub fn build(loaded: &LoadedScene) -> Result<Built, BuildError> {
    build_until(loaded, None)
}

/// [`build`], ended early (an error, nothing made) once `stop` is raised: growth, the long
/// part (seconds at a million cells), looks at it for every neuron; plating once it is done.
pub fn build_until(
    loaded: &LoadedScene,
    stop: Option<&std::sync::atomic::AtomicBool>,
) -> Result<Built, BuildError> {
    let scene = &loaded.scene;
    let seed = scene.run.seed;
    // Again here, not only in validation: `bench` enlarges a validated scene's dish.
    if let Some((key, message)) = crate::scene::memory::check(scene) {
        let keys = crate::scene::validate::Keys::of(scene);
        let key = keys.key(key.field(scene)).unwrap_or_default().to_string();
        return Err(BuildError::Memory { key, message });
    }
    let array = array_for(loaded).map_err(|e| {
        let key = match &e {
            ArrayError::Reference(_) => "electrodes.reference",
            _ => "electrodes.file",
        };
        BuildError::array_at(loaded, key, e)
    })?;
    // Pad sets must name pads of this array.
    for (i, e) in scene.stimulus.epochs.iter().enumerate() {
        if let PadSet::List(_) = e.pads {
            let key = format!("stimulus.epochs.{i}.pads");
            array
                .pads(&e.pads, &key)
                .map_err(|err| BuildError::array_at(loaded, &key, err))?;
        }
    }
    let t0 = Instant::now();
    let (map, plated) = plate_scene(loaded)?;
    let plating_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let dish_um = scene.dish.size_um as f32;
    let synapses = growth::grow(
        &plated.cells,
        dish_um,
        &scene.growth,
        &scene.synapses,
        seed,
        stop,
    )?;
    let growth_seconds = t1.elapsed().as_secs_f64();
    Ok(Built {
        culture: Culture {
            seed,
            scene_toml: loaded.to_toml(),
            dish_um,
            site_um: scene.dish.site_um as f32,
            cells_plated: plated.cells_plated,
            cells: plated.cells,
            synapses,
            array,
        },
        map,
        plating_seconds,
        growth_seconds,
    })
}

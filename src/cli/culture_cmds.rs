//! `build`, `info` and `scene`: the culture and the scene, without simulating.

use std::process::ExitCode;

use anyhow::{Result, bail};

use super::args::{BuildArgs, InfoArgs, PrintSceneArgs};
use super::{load, note, stdout};
use crate::culture::{self, file, map, stats};

/// `culturesim build`: plate and grow, write the culture file (and its map).
pub fn build(a: BuildArgs) -> Result<ExitCode> {
    let loaded = load(Some(&a.scene), &a.scene_args)?;
    let built = culture::build(&loaded)?;
    file::save(&built.culture, &a.output)?;
    if let Some(png) = &a.map {
        map::save_png(&built.culture, &built.map, png).map_err(anyhow::Error::msg)?;
    }
    let st = stats::stats(&built.culture);
    note(&format!(
        "built {}: {} cells alive of {} plated, {} synapses (mean out-degree {:.2}); \
         plating {:.2} s, growth {:.2} s",
        a.output.display(),
        st.cells_alive,
        st.cells_plated,
        st.synapses,
        st.mean_out_degree,
        built.plating_seconds,
        built.growth_seconds
    ));
    if a.json {
        stdout(&format!("{}\n", serde_json::to_string_pretty(&st)?))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// `culturesim info`: statistics of a culture file, or of the culture a scene would build.
pub fn info(a: InfoArgs) -> Result<ExitCode> {
    let path = &a.file;
    let culture = if file::looks_like_culture(path) {
        if !a.scene_args.set.is_empty() || a.scene_args.seed.is_some() {
            bail!(
                "{} is a culture file, already built: --set and --seed apply to scene files \
                 (rebuild it with `culturesim build SCENE --set ...`)",
                path.display()
            );
        }
        file::load(path)?
    } else {
        // Not a culture file: read it as a scene and build it in memory.
        let loaded = load(Some(path), &a.scene_args)?;
        culture::build(&loaded)?.culture
    };
    let st = stats::stats(&culture);
    if a.json {
        stdout(&format!("{}\n", serde_json::to_string_pretty(&st)?))?;
    } else {
        stdout(&st.to_text())?;
    }
    Ok(ExitCode::SUCCESS)
}

/// `culturesim scene`: the scene with every key written out.
pub fn scene(a: PrintSceneArgs) -> Result<ExitCode> {
    let loaded = load(a.scene.as_deref(), &a.scene_args)?;
    stdout(&loaded.to_toml())?;
    Ok(ExitCode::SUCCESS)
}

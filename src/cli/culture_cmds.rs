//! `build`, `info` and `scene`: the culture and the scene, without simulating.

use std::process::ExitCode;

use anyhow::{Context, Result, bail};

use super::args::{BuildArgs, InfoArgs, PrintSceneArgs};
use super::{load, note, stdout};
use crate::culture::{self, file, stats};
use crate::files::claim::Claims;
use crate::io::plot::map;

/// `culturesim build`: plate and grow, write the culture file (and its map).
pub fn build(a: BuildArgs) -> Result<ExitCode> {
    // A map path of an unknown format is refused before the work, as is an output that cannot
    // be written or is another process's.
    if let Some(m) = &a.map {
        crate::io::plot::Format::of(m).map_err(anyhow::Error::msg)?;
    }
    let _outputs = Claims::new()
        .file("-o", Some(&a.output))
        .file("--map", a.map.as_deref())
        .input("the scene", Some(&a.scene))
        .acquire()?;
    let loaded = load(Some(&a.scene), &a.scene_args)?;
    // Ctrl-C or SIGTERM ends the growth early: nothing is written.
    let stop = super::stop_on_signal();
    let built = culture::build_until(&loaded, Some(&stop))?;
    // Both outputs are made first and put into place together: a failed map leaves an existing
    // culture file as it was.
    let mut staged = crate::files::Staged::default();
    file::save_staged(&built.culture, &a.output, &mut staged)?;
    if let Some(m) = &a.map {
        let bytes = map::render(&built.culture, &built.map, m)?;
        staged
            .write(m, |w| std::io::Write::write_all(w, &bytes))
            .with_context(|| format!("--map: cannot write {}", m.display()))?;
    }
    staged
        .commit()
        .map_err(|e| anyhow::anyhow!("cannot put the outputs into place: {e}"))?;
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
    let _outputs = Claims::new()
        .file("--cells", a.cells.as_deref())
        .input("the file it describes", Some(path))
        .acquire()?;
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
        // Not a culture file: read it as a scene and build it in memory. An empty file would
        // be the built-in defaults, which is never what `info FILE` means.
        let text = match crate::files::input::read_text(path, "scene file") {
            Ok(t) => t,
            // Unreadable as text (not UTF-8): a damaged culture file, perhaps; name both.
            Err(e @ crate::files::input::InputError::Io { .. }) => bail!(
                "{} is neither a culture file (it does not start with the culturesim magic \
                 number) nor a scene: {e}",
                path.display()
            ),
            Err(e) => return Err(e.into()),
        };
        if text.bytes().all(|b| b.is_ascii_whitespace()) {
            bail!(
                "{} is empty: neither a culture file nor a scene (`culturesim info` with no \
                 keys would only describe the defaults: `culturesim scene` prints them)",
                path.display()
            );
        }
        let loaded = match crate::scene::load_scene_text(
            Some(path),
            &text,
            &a.scene_args.set,
            a.scene_args.seed,
        )
        .map_err(anyhow::Error::from)
        {
            Ok(l) => l,
            // A file that is not even TOML may be a damaged culture file: name both readings.
            Err(e)
                if matches!(
                    e.downcast_ref::<crate::scene::SceneError>(),
                    Some(
                        crate::scene::SceneError::Io { .. }
                            | crate::scene::SceneError::Parse { .. }
                    )
                ) =>
            {
                bail!(
                    "{} is neither a culture file (it does not start with the culturesim magic \
                     number) nor a scene: {e:#}",
                    path.display()
                )
            }
            Err(e) => return Err(e),
        };
        culture::build(&loaded)?.culture
    };
    if let Some(cells) = &a.cells {
        crate::culture::cells::save_cells(&culture, cells)
            .with_context(|| format!("--cells: cannot write {}", cells.display()))?;
    }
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

//! Semantic checks of a scene: values that parse but cannot describe an experiment (negative
//! sizes, probabilities outside [0, 1], a density the grid cannot hold, ...). Each error names the
//! dotted key; the loader adds the file and line.

mod dynamics;
mod pads;
mod pharmacology;
mod plating;

use super::{ArrayKind, PadSet, Scene, StimulusSource};

/// Longest run, loop, epoch or decoder period, s (115 days of 1 ms steps: `--duration`'s cap).
pub const MAX_DURATION_S: f64 = 1e7;
/// Highest camera frame rate, frames/s: one frame per 1 ms dish state.
pub const MAX_FPS: f64 = 1000.0;
/// Longest detector window, dish states (100 s at 1 kHz).
pub const MAX_DETECTOR_WINDOW: u32 = 100_000;
/// Most steps of one random walk (`growth.walk_max_steps`).
pub const MAX_WALK_STEPS: u32 = 1_000_000;
/// Most walks per neuron (`growth.walk_max_walks`).
pub const MAX_WALKS: u32 = 10_000;

/// One invalid value.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    /// Dotted key, e.g. `plating.survival` or `stimulus.epochs.2.duration_s`.
    pub key: String,
    pub message: String,
}

struct Checker {
    errors: Vec<Invalid>,
}

impl Checker {
    fn fail(&mut self, key: &str, message: String) {
        self.errors.push(Invalid {
            key: key.to_string(),
            message,
        });
    }

    fn finite(&mut self, key: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.fail(key, format!("must be a finite number, got {v}"));
            false
        }
    }

    fn positive(&mut self, key: &str, v: f64) {
        if self.finite(key, v) && v <= 0.0 {
            self.fail(key, format!("must be greater than 0, got {v}"));
        }
    }

    fn non_negative(&mut self, key: &str, v: f64) {
        if self.finite(key, v) && v < 0.0 {
            self.fail(key, format!("must not be negative, got {v}"));
        }
    }

    fn within(&mut self, key: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(key, v) && !(lo..=hi).contains(&v) {
            self.fail(key, format!("must be within [{lo}, {hi}], got {v}"));
        }
    }

    /// A duration in seconds: greater than 0 and at most [`MAX_DURATION_S`].
    fn duration(&mut self, key: &str, v: f64) {
        self.positive(key, v);
        if v.is_finite() && v > MAX_DURATION_S {
            self.fail(key, format!("must be at most {MAX_DURATION_S} s, got {v}"));
        }
    }

    fn probability(&mut self, key: &str, v: f64) {
        self.within(key, v, 0.0, 1.0);
    }
}

/// Every problem found in `scene` (empty when it is valid).
pub fn validate(scene: &Scene) -> Vec<Invalid> {
    let mut c = Checker { errors: Vec::new() };
    let s = scene;

    // Dish.
    c.positive("dish.size_um", s.dish.size_um);
    c.positive("dish.site_um", s.dish.site_um);
    let dish_ok = c.errors.is_empty();
    if dish_ok && s.dish.site_um > s.dish.size_um {
        c.fail(
            "dish.site_um",
            format!(
                "a site ({} µm) is larger than the dish ({} µm)",
                s.dish.site_um, s.dish.size_um
            ),
        );
    }
    if dish_ok && s.dish.sites_per_side() > 65_536 {
        c.fail(
            "dish.size_um",
            format!(
                "{} sites per side is more than the 65536 supported",
                s.dish.sites_per_side()
            ),
        );
    }

    // Plating.
    c.positive("plating.density_per_mm2", s.plating.density_per_mm2);
    if c.errors.is_empty() {
        let max = s.dish.max_density_per_mm2();
        if s.plating.density_per_mm2 > max {
            c.fail(
                "plating.density_per_mm2",
                format!(
                    "{} cells/mm² is more than the grid can hold: the maximum is {:.1} cells/mm² \
                     ({n}×{n} sites of {} µm on a {} µm dish, one cell per site)",
                    s.plating.density_per_mm2,
                    max,
                    s.dish.site_um,
                    s.dish.size_um,
                    n = s.dish.sites_per_side()
                ),
            );
        }
    }
    plating::check_plating(&mut c, s);

    // Memory: sizes within every cap can still need more than the machine has.
    if c.errors.is_empty()
        && let Some((key, message)) = crate::culture::memory::check(s)
    {
        c.fail(key, message);
    }

    // Growth.
    c.within(
        "growth.mean_out_degree",
        s.growth.mean_out_degree,
        0.0,
        10_000.0,
    );
    c.non_negative("growth.peak_distance_um", s.growth.peak_distance_um);
    c.positive("growth.sigma_um", s.growth.sigma_um);
    c.probability("growth.peak_probability", s.growth.peak_probability);
    c.within("growth.cutoff_sd", s.growth.cutoff_sd, 0.5, 10.0);
    c.positive("growth.walk_step_um", s.growth.walk_step_um);
    // Upper bounds: growth's work is cells × walks × steps, and a count that parses is not
    // yet one that finishes.
    if !(1..=MAX_WALK_STEPS).contains(&s.growth.walk_max_steps) {
        c.fail(
            "growth.walk_max_steps",
            format!(
                "must be within [1, {MAX_WALK_STEPS}], got {}",
                s.growth.walk_max_steps
            ),
        );
    }
    if !(1..=MAX_WALKS).contains(&s.growth.walk_max_walks) {
        c.fail(
            "growth.walk_max_walks",
            format!(
                "must be within [1, {MAX_WALKS}], got {}",
                s.growth.walk_max_walks
            ),
        );
    }
    c.positive("growth.contact_radius_um", s.growth.contact_radius_um);

    // Synapses.
    c.non_negative("synapses.weight_exc", s.synapses.weight_exc);
    c.non_negative("synapses.weight_inh", s.synapses.weight_inh);
    c.probability("synapses.weight_jitter", s.synapses.weight_jitter);
    c.positive(
        "synapses.conduction_velocity_um_per_ms",
        s.synapses.conduction_velocity_um_per_ms,
    );
    if c.errors.is_empty() {
        // The longest connection growth can make: no farther than the dish's diagonal, nor
        // than the model reaches. Its delay must fit the engines' 8-bit delay field.
        let g = &s.growth;
        let reach = match g.model {
            super::GrowthModel::Gaussian => g.cutoff_um(),
            super::GrowthModel::RandomWalk => {
                g.walk_step_um * g.walk_max_steps as f64 + g.contact_radius_um
            }
        };
        let longest = reach.min(s.dish.size_um * std::f64::consts::SQRT_2);
        let v = s.synapses.conduction_velocity_um_per_ms;
        let max = crate::engine::structs::MAX_DELAY_MS as f64;
        if (longest / v).round() > max {
            c.fail(
                "synapses.conduction_velocity_um_per_ms",
                format!(
                    "{v} µm/ms gives connections up to {longest:.0} µm long a delay of {:.0} ms, \
                     more than the {max} ms the engines hold: use more than {:.3} µm/ms",
                    (longest / v).round(),
                    longest / (max + 0.5)
                ),
            );
        }
    }

    // Neurons.
    c.probability("neurons.excitatory_fraction", s.neurons.excitatory_fraction);
    c.non_negative("neurons.noise_exc", s.neurons.noise_exc);
    c.non_negative("neurons.noise_inh", s.neurons.noise_inh);

    // Pharmacology.
    pharmacology::check_pharmacology(&mut c, &s.pharmacology);
    dynamics::check_dynamics(&mut c, s);

    // Electrodes.
    c.positive("electrodes.pitch_um", s.electrodes.pitch_um);
    c.positive("electrodes.diameter_um", s.electrodes.diameter_um);
    c.positive("electrodes.radius_um", s.electrodes.radius_um);
    match s.electrodes.array {
        ArrayKind::Mcs60mea200 => {
            let span = 7.0 * s.electrodes.pitch_um + s.electrodes.diameter_um;
            if span.is_finite() && dish_ok && span > s.dish.size_um {
                c.fail(
                    "electrodes.pitch_um",
                    format!(
                        "the 8×8 array spans {span} µm, more than the {} µm dish",
                        s.dish.size_um
                    ),
                );
            }
        }
        ArrayKind::File => {
            if s.electrodes.file.is_none() {
                c.fail(
                    "electrodes.file",
                    "array = \"file\" needs electrodes.file = \"ARRAY.toml\"".into(),
                );
            }
        }
    }

    // Stimulus.
    c.finite("stimulus.amplitude_mv", s.stimulus.amplitude_mv);
    c.positive("stimulus.pulse_width_ms", s.stimulus.pulse_width_ms);
    // One dish state per ms: a pulse rate above 1 kHz cannot be played.
    c.within(
        "stimulus.pulse_rate_hz",
        s.stimulus.pulse_rate_hz,
        0.0,
        1000.0,
    );
    if s.stimulus.pulse_rate_hz > 0.0
        && s.stimulus.pulse_width_ms * s.stimulus.pulse_rate_hz > 1000.0
    {
        c.fail(
            "stimulus.pulse_width_ms",
            format!(
                "{} ms pulses at {} Hz overlap (width × rate must be at most 1 s)",
                s.stimulus.pulse_width_ms, s.stimulus.pulse_rate_hz
            ),
        );
    }
    c.finite("stimulus.lvm_gain", s.stimulus.lvm_gain);
    if s.stimulus.source == StimulusSource::Lvm {
        if s.stimulus.lvm_file.is_none() {
            c.fail(
                "stimulus.lvm_file",
                "source = \"lvm\" needs stimulus.lvm_file = \"FILE.lvm\"".into(),
            );
        }
        if s.stimulus.lvm_channel.is_none() {
            c.fail(
                "stimulus.lvm_channel",
                "source = \"lvm\" needs stimulus.lvm_channel = \"NAME\"".into(),
            );
        }
    }
    for (i, e) in s.stimulus.epochs.iter().enumerate() {
        c.within(
            &format!("stimulus.epochs.{i}.duration_s"),
            e.duration_s,
            0.0,
            MAX_DURATION_S,
        );
        match &e.pads {
            PadSet::Named(name) if !["none", "left", "right", "all"].contains(&name.as_str()) => c
                .fail(
                    &format!("stimulus.epochs.{i}.pads"),
                    format!(
                        "unknown pad set `{name}`: use none, left, right, all or a list of \
                         electrode names"
                    ),
                ),
            PadSet::List(names) if names.is_empty() => c.fail(
                &format!("stimulus.epochs.{i}.pads"),
                "an empty list: write \"none\" for no stimulation".into(),
            ),
            _ => {}
        }
    }

    // Readout.
    c.positive("readout.gain_v_per_mv", s.readout.gain_v_per_mv);
    c.non_negative("readout.noise_mv_rms", s.readout.noise_mv_rms);
    c.non_negative("readout.mains_mv", s.readout.mains_mv);
    if ![0.0, 50.0, 60.0].contains(&s.readout.mains_hz) {
        c.fail(
            "readout.mains_hz",
            format!("must be 0 (off), 50 or 60, got {}", s.readout.mains_hz),
        );
    }

    // Backend.
    if ![0.0, 50.0, 60.0].contains(&s.backend.notch_hz) {
        c.fail(
            "backend.notch_hz",
            format!("must be 0 (off), 50 or 60, got {}", s.backend.notch_hz),
        );
    }
    if !(1..=MAX_DETECTOR_WINDOW).contains(&s.detector.window) {
        c.fail(
            "detector.window",
            format!(
                "must be within [1, {MAX_DETECTOR_WINDOW}] dish states, got {}",
                s.detector.window
            ),
        );
    }
    c.positive("detector.threshold_sd", s.detector.threshold_sd);
    c.within("detector.blank_ms", s.detector.blank_ms, 0.0, 1000.0);
    c.finite("stimulus.artefact_gain", s.stimulus.artefact_gain);
    c.non_negative("activation.beta_per_s", s.activation.beta_per_s);
    c.positive("activation.delta", s.activation.delta);
    c.duration("control.period_s", s.control.period_s);
    c.non_negative("control.deadband", s.control.deadband);
    if s.control.templates.is_empty() {
        c.fail(
            "control.templates",
            "at least one template is needed".into(),
        );
    }
    for (i, t) in s.control.templates.iter().enumerate() {
        if t.name.is_empty() {
            c.fail(
                &format!("control.templates.{i}.name"),
                "must not be empty".into(),
            );
        }
        if s.control.templates[..i].iter().any(|o| o.name == t.name) {
            c.fail(
                &format!("control.templates.{i}.name"),
                format!("`{}` appears twice", t.name),
            );
        }
        if t.issues().is_none() {
            c.fail(
                &format!("control.templates.{i}.command"),
                format!(
                    "template `{}` names no command: give command = \"left\", \"right\", \
                     \"up\", \"down\" or \"hold\"",
                    t.name
                ),
            );
        }
        c.within(&format!("control.templates.{i}.value"), t.value, 0.0, 1.0);
        if let PadSet::Named(n) = &t.pads
            && !["left", "right", "all"].contains(&n.as_str())
        {
            c.fail(
                &format!("control.templates.{i}.pads"),
                format!("unknown pad set `{n}`: use left, right, all or a list of names"),
            );
        }
    }

    // Arm and camera.
    c.non_negative("arm.yaw_speed_deg_per_s", s.arm.yaw_speed_deg_per_s);
    if c.finite("arm.yaw_min_deg", s.arm.yaw_min_deg)
        && c.finite("arm.yaw_max_deg", s.arm.yaw_max_deg)
        && s.arm.yaw_min_deg >= s.arm.yaw_max_deg
    {
        c.fail(
            "arm.yaw_max_deg",
            format!(
                "must be greater than arm.yaw_min_deg ({})",
                s.arm.yaw_min_deg
            ),
        );
    }
    let m = &s.arm.manus;
    c.within("arm.manus.cycle_s", m.cycle_s, 0.001, 1.0);
    c.within("arm.manus.deadman_s", m.deadman_s, 0.01, 60.0);
    c.within("arm.manus.link_timeout_s", m.link_timeout_s, 0.01, 60.0);
    c.within(
        "arm.manus.connect_timeout_s",
        m.connect_timeout_s,
        0.01,
        600.0,
    );
    c.within(
        "arm.manus.joint_deg_s_per_unit",
        m.joint_deg_s_per_unit,
        0.01,
        100.0,
    );
    if !(1..=10).contains(&m.max_joint_units) {
        c.fail(
            "arm.manus.max_joint_units",
            format!("must be within [1, 10], got {}", m.max_joint_units),
        );
    }
    for (i, &g) in m.axis_signs.iter().enumerate() {
        if g != 1.0 && g != -1.0 {
            c.fail(
                &format!("arm.manus.axis_signs.{i}"),
                format!("must be 1 or -1, got {g}"),
            );
        }
    }
    if s.camera.width_px == 0 || s.camera.width_px > 8192 {
        c.fail("camera.width_px", "must be within [1, 8192]".into());
    }
    if s.camera.height_px == 0 || s.camera.height_px > 8192 {
        c.fail("camera.height_px", "must be within [1, 8192]".into());
    }
    // A frame per dish state at most: each frame is rendered and perceived, and frames due are
    // caught up before every batch.
    if c.finite("camera.fps", s.camera.fps) && !(s.camera.fps > 0.0 && s.camera.fps <= MAX_FPS) {
        c.fail(
            "camera.fps",
            format!("must be within (0, {MAX_FPS}], got {}", s.camera.fps),
        );
    }
    if c.finite("camera.fov_deg", s.camera.fov_deg)
        && !(s.camera.fov_deg > 0.0 && s.camera.fov_deg < 180.0)
    {
        c.fail(
            "camera.fov_deg",
            format!("must be within (0, 180), got {}", s.camera.fov_deg),
        );
    }
    c.finite("camera.target_azimuth_deg", s.camera.target_azimuth_deg);
    c.within(
        "camera.target_elevation_deg",
        s.camera.target_elevation_deg,
        -89.0,
        89.0,
    );
    c.within(
        "camera.target_size_deg",
        s.camera.target_size_deg,
        0.0,
        180.0,
    );
    for (i, d) in s.camera.distractors.iter().enumerate() {
        c.finite(
            &format!("camera.distractors.{i}.azimuth_deg"),
            d.azimuth_deg,
        );
        c.within(
            &format!("camera.distractors.{i}.elevation_deg"),
            d.elevation_deg,
            -89.0,
            89.0,
        );
        c.within(
            &format!("camera.distractors.{i}.size_deg"),
            d.size_deg,
            0.0,
            180.0,
        );
    }
    if let (crate::scene::CameraSource::Dir | crate::scene::CameraSource::V4l, None) =
        (s.camera.source, &s.camera.path)
    {
        c.fail(
            "camera.path",
            "a `dir` or `v4l` camera needs a path (a folder or a device)".into(),
        );
    }
    c.within(
        "perception.hue_min_deg",
        s.perception.hue_min_deg,
        0.0,
        360.0,
    );
    c.within(
        "perception.hue_max_deg",
        s.perception.hue_max_deg,
        0.0,
        360.0,
    );
    c.probability("perception.min_saturation", s.perception.min_saturation);
    c.probability("perception.min_value", s.perception.min_value);
    c.probability("perception.min_fraction", s.perception.min_fraction);
    c.duration("loop.duration_s", s.closed_loop.duration_s);
    if !(1..=1000).contains(&s.closed_loop.batch_ms) {
        c.fail(
            "loop.batch_ms",
            format!("must be within [1, 1000], got {}", s.closed_loop.batch_ms),
        );
    }

    // Run.
    if let Some(d) = s.run.duration_s {
        c.duration("run.duration_s", d);
    }
    if !(1..=10_000).contains(&s.run.batch_steps) {
        c.fail(
            "run.batch_steps",
            format!("must be within [1, 10000], got {}", s.run.batch_steps),
        );
    }
    if s.run.raster_capacity > 1 << 26 {
        c.fail(
            "run.raster_capacity",
            "must be at most 67108864 (0 = automatic)".into(),
        );
    }
    if s.neurons.heterogeneity
        && (s.neurons.excitatory_class != super::NeuronClass::Rs
            || s.neurons.inhibitory_class != super::NeuronClass::Fs)
    {
        c.fail(
            "neurons.heterogeneity",
            "Izhikevich 2003 heterogeneity spreads RS and FS parameters: it needs \
             excitatory_class = \"rs\" and inhibitory_class = \"fs\""
                .into(),
        );
    }
    // Pad names, against the built-in array (a array file is read, and checked, with the
    // culture): a name no electrode has, or the reference in a stimulus epoch, named by key and
    // line here rather than when the run starts.
    if c.errors.is_empty() && s.electrodes.array == ArrayKind::Mcs60mea200 {
        pads::check_pad_names(&mut c, s);
    }
    c.errors
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        assert_eq!(validate(&Scene::default()), vec![]);
    }

    #[test]
    fn density_error_names_the_maximum() {
        let mut s = Scene::default();
        s.plating.density_per_mm2 = 5000.0;
        let e = validate(&s);
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].key, "plating.density_per_mm2");
        assert!(e[0].message.contains("1102.2"), "{}", e[0].message);
    }
}

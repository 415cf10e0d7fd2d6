//! Semantic checks of a scene: values that parse but cannot describe an experiment (negative
//! sizes, probabilities outside [0, 1], a density the grid cannot hold, ...). Each error names the
//! dotted key; the loader adds the file and line.

mod dynamics;
mod keys;
mod pads;
mod pharmacology;
mod plating;
mod readout;
mod training;

use super::{ArrayKind, PadSet, Scene, StimulusSource};
pub use keys::Keys;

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

/// Collects the problems of one scene; every check is given the value it checks, a reference
/// into the scene, and names it by the key the scene file writes ([`keys`]).
struct Checker {
    keys: Keys,
    errors: Vec<Invalid>,
}

impl Checker {
    /// The dotted key of `at`, a value of the scene being checked.
    fn key<V: ?Sized>(&self, at: &V) -> String {
        match self.keys.key(at) {
            Some(k) => k.to_string(),
            None => {
                debug_assert!(false, "a value that is not part of the scene was checked");
                "(unknown key)".into()
            }
        }
    }

    fn fail<V: ?Sized>(&mut self, at: &V, message: String) {
        let key = self.key(at);
        self.errors.push(Invalid { key, message });
    }

    fn finite(&mut self, v: &f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.fail(v, format!("must be a finite number, got {v}"));
            false
        }
    }

    fn positive(&mut self, v: &f64) {
        if self.finite(v) && *v <= 0.0 {
            self.fail(v, format!("must be greater than 0, got {v}"));
        }
    }

    fn non_negative(&mut self, v: &f64) {
        if self.finite(v) && *v < 0.0 {
            self.fail(v, format!("must not be negative, got {v}"));
        }
    }

    fn within(&mut self, v: &f64, lo: f64, hi: f64) {
        if self.finite(v) && !(lo..=hi).contains(v) {
            self.fail(v, format!("must be within [{lo}, {hi}], got {v}"));
        }
    }

    /// A whole number within `[lo, hi]`.
    fn count<N>(&mut self, v: &N, lo: N, hi: N, unit: &str)
    where
        N: PartialOrd + std::fmt::Display + Copy,
    {
        if !(lo..=hi).contains(v) {
            self.fail(v, format!("must be within [{lo}, {hi}]{unit}, got {v}"));
        }
    }

    /// A duration in seconds: greater than 0 and at most [`MAX_DURATION_S`].
    fn duration(&mut self, v: &f64) {
        self.positive(v);
        if v.is_finite() && *v > MAX_DURATION_S {
            self.fail(v, format!("must be at most {MAX_DURATION_S} s, got {v}"));
        }
    }

    fn probability(&mut self, v: &f64) {
        self.within(v, 0.0, 1.0);
    }
}

/// Every problem found in `scene` (empty when it is valid).
pub fn validate(scene: &Scene) -> Vec<Invalid> {
    let mut c = Checker {
        keys: Keys::of(scene),
        errors: Vec::new(),
    };
    let s = scene;

    // Dish.
    c.positive(&s.dish.size_um);
    c.positive(&s.dish.site_um);
    let dish_ok = c.errors.is_empty();
    if dish_ok && s.dish.site_um > s.dish.size_um {
        c.fail(
            &s.dish.site_um,
            format!(
                "a site ({} µm) is larger than the dish ({} µm)",
                s.dish.site_um, s.dish.size_um
            ),
        );
    }
    if dish_ok && s.dish.sites_per_side() > 65_536 {
        c.fail(
            &s.dish.size_um,
            format!(
                "{} sites per side is more than the 65536 supported",
                s.dish.sites_per_side()
            ),
        );
    }

    // Plating.
    c.positive(&s.plating.density_per_mm2);
    if c.errors.is_empty() {
        let max = s.dish.max_density_per_mm2();
        if s.plating.density_per_mm2 > max {
            c.fail(
                &s.plating.density_per_mm2,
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
        && let Some((key, message)) = crate::scene::memory::check(s)
    {
        c.fail(key.field(s), message);
    }

    // Growth.
    c.within(&s.growth.mean_out_degree, 0.0, 10_000.0);
    c.non_negative(&s.growth.peak_distance_um);
    c.positive(&s.growth.sigma_um);
    c.probability(&s.growth.peak_probability);
    c.within(&s.growth.cutoff_sd, 0.5, 10.0);
    c.positive(&s.growth.walk_step_um);
    // Upper bounds: growth's work is cells × walks × steps, and a count that parses is not
    // yet one that finishes.
    c.count(&s.growth.walk_max_steps, 1, MAX_WALK_STEPS, "");
    c.count(&s.growth.walk_max_walks, 1, MAX_WALKS, "");
    c.positive(&s.growth.contact_radius_um);

    // Synapses.
    c.non_negative(&s.synapses.weight_exc);
    c.non_negative(&s.synapses.weight_inh);
    c.probability(&s.synapses.weight_jitter);
    c.positive(&s.synapses.conduction_velocity_um_per_ms);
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
        let max = crate::limits::MAX_DELAY_MS as f64;
        if (longest / v).round() > max {
            c.fail(
                &s.synapses.conduction_velocity_um_per_ms,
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
    c.probability(&s.neurons.excitatory_fraction);
    c.non_negative(&s.neurons.noise_exc);
    c.non_negative(&s.neurons.noise_inh);

    // Pharmacology.
    pharmacology::check_pharmacology(&mut c, &s.pharmacology);
    dynamics::check_dynamics(&mut c, s);
    training::check_training(&mut c, s);

    // Electrodes.
    c.positive(&s.electrodes.pitch_um);
    c.positive(&s.electrodes.diameter_um);
    c.positive(&s.electrodes.radius_um);
    match s.electrodes.array {
        ArrayKind::Mcs60mea200 => {
            let span = 7.0 * s.electrodes.pitch_um + s.electrodes.diameter_um;
            if span.is_finite() && dish_ok && span > s.dish.size_um {
                c.fail(
                    &s.electrodes.pitch_um,
                    format!(
                        "the 8×8 array spans {span} µm, more than the {} µm dish",
                        s.dish.size_um
                    ),
                );
            }
        }
        ArrayKind::File => {
            if s.electrodes.file.is_none() {
                let (array, file) = (c.key(&s.electrodes.array), c.key(&s.electrodes.file));
                c.fail(
                    &s.electrodes.file,
                    format!("{array} = \"file\" needs {file} = \"ARRAY.toml\""),
                );
            }
        }
    }

    // Stimulus.
    c.finite(&s.stimulus.amplitude_mv);
    c.positive(&s.stimulus.pulse_width_ms);
    // One dish state per ms: a pulse rate above 1 kHz cannot be played.
    c.within(&s.stimulus.pulse_rate_hz, 0.0, 1000.0);
    if s.stimulus.pulse_rate_hz > 0.0
        && s.stimulus.pulse_width_ms * s.stimulus.pulse_rate_hz > 1000.0
    {
        c.fail(
            &s.stimulus.pulse_width_ms,
            format!(
                "{} ms pulses at {} Hz overlap (width × rate must be at most 1 s)",
                s.stimulus.pulse_width_ms, s.stimulus.pulse_rate_hz
            ),
        );
    }
    c.finite(&s.stimulus.lvm_gain);
    if s.stimulus.source == StimulusSource::Lvm {
        let source = c.key(&s.stimulus.source);
        if s.stimulus.lvm_file.is_none() {
            let file = c.key(&s.stimulus.lvm_file);
            c.fail(
                &s.stimulus.lvm_file,
                format!("{source} = \"lvm\" needs {file} = \"FILE.lvm\""),
            );
        }
        if s.stimulus.lvm_channel.is_none() {
            let channel = c.key(&s.stimulus.lvm_channel);
            c.fail(
                &s.stimulus.lvm_channel,
                format!("{source} = \"lvm\" needs {channel} = \"NAME\""),
            );
        }
    }
    for e in &s.stimulus.epochs {
        c.within(&e.duration_s, 0.0, MAX_DURATION_S);
        match &e.pads {
            PadSet::Named(name) if !["none", "left", "right", "all"].contains(&name.as_str()) => c
                .fail(
                    &e.pads,
                    format!(
                        "unknown pad set `{name}`: use none, left, right, all or a list of \
                         electrode names"
                    ),
                ),
            PadSet::List(names) if names.is_empty() => c.fail(
                &e.pads,
                "an empty list: write \"none\" for no stimulation".into(),
            ),
            _ => {}
        }
    }

    // Readout.
    c.positive(&s.readout.gain_v_per_mv);
    c.non_negative(&s.readout.noise_mv_rms);
    c.non_negative(&s.readout.mains_mv);
    if ![0.0, 50.0, 60.0].contains(&s.readout.mains_hz) {
        c.fail(
            &s.readout.mains_hz,
            format!("must be 0 (off), 50 or 60, got {}", s.readout.mains_hz),
        );
    }
    readout::check_readout(&mut c, &s.readout);

    // Backend.
    if ![0.0, 50.0, 60.0].contains(&s.backend.notch_hz) {
        c.fail(
            &s.backend.notch_hz,
            format!("must be 0 (off), 50 or 60, got {}", s.backend.notch_hz),
        );
    }
    c.count(&s.detector.window, 1, MAX_DETECTOR_WINDOW, " dish states");
    c.positive(&s.detector.threshold_sd);
    c.within(&s.detector.blank_ms, 0.0, 1000.0);
    c.within(&s.detector.blank_all_ms, 0.0, 1000.0);
    let nyquist = s.readout.rate_hz() / 2.0;
    for f in [&s.backend.highpass_hz, &s.backend.lowpass_hz] {
        if c.finite(f) && (*f < 0.0 || *f >= nyquist) {
            c.fail(
                f,
                format!(
                    "must be 0 (off) or a frequency below the readout's Nyquist frequency \
                     ({nyquist} Hz), got {f}"
                ),
            );
        }
    }
    if s.backend.highpass_hz > 0.0
        && s.backend.lowpass_hz > 0.0
        && s.backend.highpass_hz >= s.backend.lowpass_hz
    {
        c.fail(
            &s.backend.lowpass_hz,
            format!(
                "must be above backend.highpass_hz ({} Hz) for a band, got {}",
                s.backend.highpass_hz, s.backend.lowpass_hz
            ),
        );
    }
    c.finite(&s.stimulus.artefact_gain);
    c.non_negative(&s.activation.beta_per_s);
    c.positive(&s.activation.delta);
    c.duration(&s.control.period_s);
    c.non_negative(&s.control.deadband);
    if s.control.templates.is_empty() {
        c.fail(
            &s.control.templates,
            "at least one template is needed".into(),
        );
    }
    for (i, t) in s.control.templates.iter().enumerate() {
        if t.name.is_empty() {
            c.fail(&t.name, "must not be empty".into());
        }
        if s.control.templates[..i].iter().any(|o| o.name == t.name) {
            c.fail(&t.name, format!("`{}` appears twice", t.name));
        }
        if t.issues().is_none() {
            c.fail(
                &t.command,
                format!(
                    "template `{}` names no command: give command = \"left\", \"right\", \
                     \"up\", \"down\" or \"hold\"",
                    t.name
                ),
            );
        }
        c.within(&t.value, 0.0, 1.0);
        if let PadSet::Named(n) = &t.pads
            && !["left", "right", "all"].contains(&n.as_str())
        {
            c.fail(
                &t.pads,
                format!("unknown pad set `{n}`: use left, right, all or a list of names"),
            );
        }
    }

    // Arm and camera.
    c.non_negative(&s.arm.yaw_speed_deg_per_s);
    if c.finite(&s.arm.yaw_min_deg)
        && c.finite(&s.arm.yaw_max_deg)
        && s.arm.yaw_min_deg >= s.arm.yaw_max_deg
    {
        let min = c.key(&s.arm.yaw_min_deg);
        c.fail(
            &s.arm.yaw_max_deg,
            format!("must be greater than {min} ({})", s.arm.yaw_min_deg),
        );
    }
    let m = &s.arm.manus;
    c.within(&m.cycle_s, 0.001, 1.0);
    c.within(&m.deadman_s, 0.01, 60.0);
    c.within(&m.link_timeout_s, 0.01, 60.0);
    c.within(&m.connect_timeout_s, 0.01, 600.0);
    c.within(&m.joint_deg_s_per_unit, 0.01, 100.0);
    c.count(&m.max_joint_units, 1, 10, "");
    for g in &m.axis_signs {
        if *g != 1.0 && *g != -1.0 {
            c.fail(g, format!("must be 1 or -1, got {g}"));
        }
    }
    c.count(&s.camera.width_px, 1, 8192, " px");
    c.count(&s.camera.height_px, 1, 8192, " px");
    // A frame per dish state at most: each frame is rendered and perceived, and frames due are
    // caught up before every batch.
    if c.finite(&s.camera.fps) && !(s.camera.fps > 0.0 && s.camera.fps <= MAX_FPS) {
        c.fail(
            &s.camera.fps,
            format!("must be within (0, {MAX_FPS}], got {}", s.camera.fps),
        );
    }
    if c.finite(&s.camera.fov_deg) && !(s.camera.fov_deg > 0.0 && s.camera.fov_deg < 180.0) {
        c.fail(
            &s.camera.fov_deg,
            format!("must be within (0, 180), got {}", s.camera.fov_deg),
        );
    }
    c.finite(&s.camera.target_azimuth_deg);
    c.within(&s.camera.target_elevation_deg, -89.0, 89.0);
    c.within(&s.camera.target_size_deg, 0.0, 180.0);
    for d in &s.camera.distractors {
        c.finite(&d.azimuth_deg);
        c.within(&d.elevation_deg, -89.0, 89.0);
        c.within(&d.size_deg, 0.0, 180.0);
    }
    if let (crate::scene::CameraSource::Dir | crate::scene::CameraSource::V4l, None) =
        (s.camera.source, &s.camera.path)
    {
        c.fail(
            &s.camera.path,
            "a `dir` or `v4l` camera needs a path (a folder or a device)".into(),
        );
    }
    c.within(&s.perception.hue_min_deg, 0.0, 360.0);
    c.within(&s.perception.hue_max_deg, 0.0, 360.0);
    c.probability(&s.perception.min_saturation);
    c.probability(&s.perception.min_value);
    c.probability(&s.perception.min_fraction);
    c.duration(&s.closed_loop.duration_s);
    c.count(&s.closed_loop.batch_ms, 1, 1000, " ms");
    // LSL.
    let rate = s.readout.rate_hz();
    if c.finite(&s.lsl.signal_rate_hz) && s.lsl.signal_rate_hz != 0.0 {
        let k = rate / s.lsl.signal_rate_hz;
        if !(s.lsl.signal_rate_hz > 0.0 && k >= 1.0 && (k - k.round()).abs() < 1e-9) {
            c.fail(
                &s.lsl.signal_rate_hz,
                format!(
                    "{} Hz: give 0 (the readout's {rate} Hz) or a whole divisor of {rate}",
                    s.lsl.signal_rate_hz
                ),
            );
        }
    }
    c.count(&s.lsl.chunk_ms, 1, 1000, " ms");
    c.count(&s.lsl.buffer_s, 1, 3600, " s");
    c.within(&s.lsl.timeout_s, 0.001, 3600.0);
    c.within(&s.lsl.wait_for_consumer_s, 0.0, 3600.0);

    // Run.
    if let Some(d) = &s.run.duration_s {
        c.duration(d);
    }
    c.count(&s.run.batch_steps, 1, 10_000, " steps");
    if s.run.raster_capacity > 1 << 26 {
        c.fail(
            &s.run.raster_capacity,
            "must be at most 67108864 (0 = automatic)".into(),
        );
    }
    if s.neurons.heterogeneity
        && (s.neurons.excitatory_class != super::NeuronClass::Rs
            || s.neurons.inhibitory_class != super::NeuronClass::Fs)
    {
        let (e, i) = (
            c.key(&s.neurons.excitatory_class),
            c.key(&s.neurons.inhibitory_class),
        );
        c.fail(
            &s.neurons.heterogeneity,
            format!(
                "Izhikevich 2003 heterogeneity spreads RS and FS parameters: it needs {e} = \
                 \"rs\" and {i} = \"fs\""
            ),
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

    /// Every number of the scene made NaN, 0, or past every bound: each check that fires
    /// names a key the scene file writes (a check handed a copy of its value, not the value,
    /// would name none).
    #[test]
    fn every_check_names_a_key_of_the_scene() {
        /// What a leaf value becomes (`None`: left as it is).
        type Poison = dyn Fn(&toml::Value) -> Option<toml::Value>;
        fn poison(v: &mut toml::Value, with: &Poison) {
            match v {
                toml::Value::Table(t) => t.iter_mut().for_each(|(_, v)| poison(v, with)),
                toml::Value::Array(a) => a.iter_mut().for_each(|v| poison(v, with)),
                v => {
                    if let Some(new) = with(v) {
                        *v = new;
                    }
                }
            }
        }
        let mut base = Scene::default();
        base.run.duration_s = Some(1.0);
        base.stimulus.lvm_file = Some("x.lvm".into());
        base.plating.clusters = Some(Default::default());
        base.camera.distractors = vec![crate::scene::Distractor {
            azimuth_deg: 0.0,
            elevation_deg: 0.0,
            size_deg: 1.0,
            rgb: [0, 0, 255],
        }];
        let table = toml::Value::try_from(&base).unwrap();
        let poisons: [&Poison; 4] = [
            &|v| v.is_float().then_some(toml::Value::Float(f64::NAN)),
            &|v| v.is_float().then_some(toml::Value::Float(-1e300)),
            &|v| match v {
                toml::Value::Float(_) => Some(toml::Value::Float(1e300)),
                toml::Value::Integer(_) => Some(toml::Value::Integer(i32::MAX as i64)),
                _ => None,
            },
            &|v| match v {
                toml::Value::Float(_) => Some(toml::Value::Float(0.0)),
                toml::Value::Integer(_) => Some(toml::Value::Integer(0)),
                _ => None,
            },
        ];
        let mut seen = std::collections::BTreeSet::new();
        for p in poisons {
            let mut t = table.clone();
            poison(&mut t, p);
            let Ok(s) = t.try_into::<Scene>() else {
                continue;
            };
            for e in validate(&s) {
                assert!(!e.key.contains("unknown"), "{}: {}", e.key, e.message);
                seen.insert(e.key);
            }
        }
        // Most keys have a check that fires on one of the poisons.
        assert!(seen.len() > 80, "{} keys: {seen:?}", seen.len());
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

//! Validation of `[readout]`: each model's keys in range, and neither model given the other's.

use super::Checker;

/// The readout model's keys: each model's in range, and neither model given the other's.
pub(super) fn check_readout(c: &mut Checker, r: &crate::scene::Readout) {
    use crate::scene::ReadoutModel;
    let d = crate::scene::Readout::default();
    let extracellular: [(&f64, f64); 12] = [
        (&r.sample_rate_hz, d.sample_rate_hz),
        (&r.uv_per_unit, d.uv_per_unit),
        (&r.range_uv, d.range_uv),
        (&r.noise_uv_rms, d.noise_uv_rms),
        (&r.background_uv_rms, d.background_uv_rms),
        (&r.background_length_um, d.background_length_um),
        (&r.mains_uv, d.mains_uv),
        (&r.amplitude_uv, d.amplitude_uv),
        (&r.amplitude_spread, d.amplitude_spread),
        (&r.artefact_uv_per_mv, d.artefact_uv_per_mv),
        (&r.artefact_recovery_ms, d.artefact_recovery_ms),
        (&r.gain_v_per_mv, d.gain_v_per_mv),
    ];
    match r.model {
        ReadoutModel::Paper => {
            for (v, default) in &extracellular[..11] {
                if **v != *default {
                    c.fail(
                        *v,
                        "is a key of the extracellular readout: set readout.model = \
                         \"extracellular\" to use it (the paper model records voltage sums)"
                            .into(),
                    );
                }
            }
            if r.storage != d.storage {
                c.fail(
                    &r.storage,
                    "is a key of the extracellular readout: set readout.model = \
                     \"extracellular\" to use it"
                        .into(),
                );
            }
        }
        ReadoutModel::Extracellular => {
            for v in [&r.noise_mv_rms, &r.mains_mv] {
                if *v != 0.0 {
                    c.fail(
                        v,
                        "is the paper model's (mV of a voltage sum); the extracellular \
                         readout's are readout.noise_uv_rms and readout.mains_uv"
                            .into(),
                    );
                }
            }
            if r.gain_v_per_mv != d.gain_v_per_mv {
                c.fail(
                    &r.gain_v_per_mv,
                    "is the paper model's; the extracellular readout records µV (stored as \
                     counts of readout.uv_per_unit)"
                        .into(),
                );
            }
            let rate = r.sample_rate_hz;
            if c.finite(&r.sample_rate_hz)
                && (!(10_000.0..=50_000.0).contains(&rate) || rate % 1000.0 != 0.0)
            {
                c.fail(
                    &r.sample_rate_hz,
                    format!(
                        "must be a whole number of kHz from 10 000 to 50 000 (samples per 1 ms \
                         step), got {rate}"
                    ),
                );
            }
            c.positive(&r.uv_per_unit);
            c.positive(&r.range_uv);
            if r.storage == crate::scene::SampleStorage::Int16
                && r.uv_per_unit > 0.0
                && r.range_uv > 32_767.0 * r.uv_per_unit
            {
                c.fail(
                    &r.range_uv,
                    format!(
                        "is more than int16 counts of readout.uv_per_unit hold (±{:.1} µV): \
                         lower it, raise uv_per_unit, or store floats (readout.storage = \
                         \"float\")",
                        32_767.0 * r.uv_per_unit
                    ),
                );
            }
            c.within(&r.noise_uv_rms, 0.0, 1000.0);
            c.within(&r.background_uv_rms, 0.0, 1000.0);
            c.within(&r.background_length_um, 0.0, 10_000.0);
            c.within(&r.mains_uv, 0.0, 10_000.0);
            c.within(&r.amplitude_uv, 0.0, 10_000.0);
            c.within(&r.amplitude_spread, 0.0, 2.0);
            c.within(&r.artefact_uv_per_mv, 0.0, 1e6);
            if c.finite(&r.artefact_recovery_ms)
                && !(r.artefact_recovery_ms > 0.0 && r.artefact_recovery_ms <= 100.0)
            {
                c.fail(
                    &r.artefact_recovery_ms,
                    format!("must be within (0, 100] ms, got {}", r.artefact_recovery_ms),
                );
            }
        }
    }
}

//! Shaders, checked without a GPU: every WGSL kernel parses and validates with naga; the structs
//! shared with Rust have the Rust side's size and member offsets; each kernel's bindings are the
//! bind group layout the GPU engine creates; the generated constants are exactly the Rust
//! constants; the strict SPIR-V carries NoContraction on its float arithmetic.

use std::mem::{offset_of, size_of};

use culturesim::engine::kernels::{Binding, Kernel};
use culturesim::engine::shader;
use culturesim::engine::{
    CultureParams, LearnParams, NeuronParams, ReadoutEntry, SimParams, StepParams, StimEntry,
};

#[test]
fn every_kernel_parses_and_validates() {
    for kernel in Kernel::ALL {
        if let Err(e) = shader::validate(kernel) {
            panic!("{e}");
        }
    }
}

fn struct_layout(module: &naga::Module, name: &str) -> Option<(u32, Vec<(String, u32)>)> {
    module.types.iter().find_map(|(_, ty)| match &ty.inner {
        naga::TypeInner::Struct { members, span } if ty.name.as_deref() == Some(name) => Some((
            *span,
            members
                .iter()
                .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                .collect(),
        )),
        _ => None,
    })
}

#[test]
fn shared_structs_match_the_rust_side() {
    let (module, _) = shader::validate(Kernel::Integrate).unwrap();
    let check = |name: &str, size: usize, offsets: &[(&str, usize)]| {
        let (span, members) =
            struct_layout(&module, name).unwrap_or_else(|| panic!("no struct {name} in WGSL"));
        assert_eq!(span as usize, size, "{name}: WGSL size {span}, Rust {size}");
        for &(field, off) in offsets {
            let wgsl = members
                .iter()
                .find(|(m, _)| m == field)
                .unwrap_or_else(|| panic!("{name}.{field} missing in WGSL"));
            assert_eq!(wgsl.1 as usize, off, "{name}.{field}");
        }
    };
    check(
        "SimParams",
        size_of::<SimParams>(),
        &[
            ("n_neurons", offset_of!(SimParams, n_neurons)),
            ("n_pads", offset_of!(SimParams, n_pads)),
            ("ring_slots", offset_of!(SimParams, ring_slots)),
            ("model", offset_of!(SimParams, model)),
            ("key0", offset_of!(SimParams, key0)),
            ("key1", offset_of!(SimParams, key1)),
            ("n_stim_entries", offset_of!(SimParams, n_stim_entries)),
            ("raster_capacity", offset_of!(SimParams, raster_capacity)),
            ("lif_v_rest", offset_of!(SimParams, lif_v_rest)),
            ("lif_v_reset", offset_of!(SimParams, lif_v_reset)),
            ("lif_v_threshold", offset_of!(SimParams, lif_v_threshold)),
            ("lif_decay", offset_of!(SimParams, lif_decay)),
            ("lif_gain", offset_of!(SimParams, lif_gain)),
            ("lif_refractory", offset_of!(SimParams, lif_refractory)),
            ("nmda_decay", offset_of!(SimParams, nmda_decay)),
            ("adapt_decay", offset_of!(SimParams, adapt_decay)),
            ("stp_u", offset_of!(SimParams, stp_u)),
            ("stp_inv_u", offset_of!(SimParams, stp_inv_u)),
            ("stp_rec", offset_of!(SimParams, stp_rec)),
            ("stp_fac", offset_of!(SimParams, stp_fac)),
        ],
    );
    check(
        "StepParams",
        size_of::<StepParams>(),
        &[
            ("step", offset_of!(StepParams, step)),
            ("batch_step", offset_of!(StepParams, batch_step)),
            ("stimulated", offset_of!(StepParams, stimulated)),
            ("list_counter", offset_of!(StepParams, list_counter)),
            ("g_ampa", offset_of!(StepParams, g_ampa)),
            ("g_nmda", offset_of!(StepParams, g_nmda)),
            ("g_gaba", offset_of!(StepParams, g_gaba)),
            ("g_na", offset_of!(StepParams, g_na)),
        ],
    );
    check(
        "NeuronParams",
        size_of::<NeuronParams>(),
        &[
            ("a", offset_of!(NeuronParams, a)),
            ("b", offset_of!(NeuronParams, b)),
            ("c", offset_of!(NeuronParams, c)),
            ("d", offset_of!(NeuronParams, d)),
            ("noise_scale", offset_of!(NeuronParams, noise_scale)),
            ("adapt_step", offset_of!(NeuronParams, adapt_step)),
            ("bias", offset_of!(NeuronParams, bias)),
            ("kind", offset_of!(NeuronParams, kind)),
        ],
    );
    check(
        "Culture",
        size_of::<CultureParams>(),
        &[
            ("neuron_base", offset_of!(CultureParams, neuron_base)),
            ("counter_base", offset_of!(CultureParams, counter_base)),
            ("raster_base", offset_of!(CultureParams, raster_base)),
            ("gains_base", offset_of!(CultureParams, gains_base)),
            ("params", offset_of!(CultureParams, params)),
        ],
    );
    check(
        "StimEntry",
        size_of::<StimEntry>(),
        &[
            ("neuron", offset_of!(StimEntry, neuron)),
            ("pad", offset_of!(StimEntry, pad)),
            ("weight", offset_of!(StimEntry, weight)),
        ],
    );
    check(
        "ReadoutEntry",
        size_of::<ReadoutEntry>(),
        &[
            ("neuron", offset_of!(ReadoutEntry, neuron)),
            ("weight", offset_of!(ReadoutEntry, weight)),
        ],
    );
    let (learn_module, _) = shader::validate(Kernel::LearnScale).unwrap();
    let (span, members) = struct_layout(&learn_module, "LearnParams").expect("LearnParams");
    assert_eq!(span as usize, size_of::<LearnParams>(), "LearnParams size");
    for (field, off) in [
        ("rule", offset_of!(LearnParams, rule)),
        ("w_max_f", offset_of!(LearnParams, w_max_f)),
        ("queue_cap", offset_of!(LearnParams, queue_cap)),
        ("target_rate", offset_of!(LearnParams, target_rate)),
        ("inv_period", offset_of!(LearnParams, inv_period)),
        ("decay", offset_of!(LearnParams, decay)),
    ] {
        let wgsl = members.iter().find(|(m, _)| m == field);
        assert_eq!(wgsl.map(|m| m.1 as usize), Some(off), "LearnParams.{field}");
    }
}

#[test]
fn bindings_match_the_bind_group_layouts() {
    for kernel in Kernel::ALL {
        let (module, _) = shader::validate(kernel).unwrap();
        let mut found: Vec<(u32, Binding)> = module
            .global_variables
            .iter()
            .filter_map(|(_, g)| {
                let b = g.binding.as_ref()?;
                assert_eq!(b.group, 0, "{kernel}: group {}", b.group);
                let kind = match g.space {
                    naga::AddressSpace::Uniform => {
                        if b.binding == 1 {
                            Binding::UniformDynamic
                        } else {
                            Binding::Uniform
                        }
                    }
                    naga::AddressSpace::Storage { access } => {
                        if access.contains(naga::StorageAccess::STORE) {
                            Binding::StorageReadWrite
                        } else {
                            Binding::StorageRead
                        }
                    }
                    other => panic!("{kernel}: unexpected address space {other:?}"),
                };
                Some((b.binding, kind))
            })
            .collect();
        found.sort_by_key(|&(b, _)| b);
        let want: Vec<(u32, Binding)> = kernel
            .bindings()
            .iter()
            .enumerate()
            .map(|(k, &b)| (k as u32, b))
            .collect();
        assert_eq!(found, want, "{kernel}: WGSL bindings vs the host layout");
    }
}

#[test]
fn generated_constants_are_the_rust_constants_exactly() {
    let (module, _) = shader::validate(Kernel::Integrate).unwrap();
    let value = |name: &str| -> f32 {
        let (_, c) = module
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no constant {name}"));
        match module.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::F32(v)) => v,
            ref other => panic!("{name}: {other:?}"),
        }
    };
    use culturesim::engine::rng::consts as rc;
    let mut pairs = vec![
        ("IZH_K2", culturesim::engine::cpu::IZH_K2),
        ("IZH_K1", culturesim::engine::cpu::IZH_K1),
        ("IZH_K0", culturesim::engine::cpu::IZH_K0),
        ("INV_2_24", rc::INV_2_24),
        ("LN2_HI", rc::LN2_HI),
        ("LN2_LO", rc::LN2_LO),
        ("SQRT_HALF", rc::SQRT_HALF),
        ("QUARTER_STEP", rc::QUARTER_STEP),
        ("CURRENT_SCALE", culturesim::engine::CURRENT_SCALE),
        ("READOUT_SCALE", culturesim::engine::READOUT_SCALE),
        ("V_PEAK", culturesim::engine::V_PEAK),
    ];
    let names: Vec<String> = (0..9).map(|i| format!("LOG_P{i}")).collect();
    for (i, n) in names.iter().enumerate() {
        pairs.push((n.as_str(), rc::LOG_P[i]));
    }
    for (name, want) in pairs {
        assert_eq!(value(name).to_bits(), want.to_bits(), "{name}");
    }
    assert_eq!(shader::wgsl_f32(0.04), "0x1.47ae14p-5f");
    assert_eq!(shader::wgsl_f32(-2.5), "-0x1.400000p1f");
}

#[test]
fn strict_spirv_decorates_float_arithmetic() {
    for kernel in Kernel::ALL {
        let (words, decorated) = shader::strict_spirv(kernel).unwrap();
        assert_eq!(words[0], 0x0723_0203, "SPIR-V magic");
        let module = rspirv::dr::load_words(&words).unwrap();
        let no_contraction = module
            .annotations
            .iter()
            .filter(|i| {
                i.operands.iter().any(|o| {
                    matches!(
                        o,
                        rspirv::dr::Operand::Decoration(rspirv::spirv::Decoration::NoContraction)
                    )
                })
            })
            .count();
        assert_eq!(no_contraction, decorated, "{kernel}");
        // Every float add/sub/mul in the module is decorated.
        let mut float_ops = 0;
        for f in &module.functions {
            for b in &f.blocks {
                for i in &b.instructions {
                    use rspirv::spirv::Op;
                    if matches!(i.class.opcode, Op::FAdd | Op::FSub | Op::FMul | Op::FNegate) {
                        float_ops += 1;
                    }
                }
            }
        }
        assert!(
            decorated >= float_ops,
            "{kernel}: {decorated} decorated of {float_ops}"
        );
        if kernel == Kernel::Integrate {
            assert!(
                decorated > 100,
                "integrate has only {decorated} float operations?"
            );
        }
    }
}

//! The kernels of a step, named once: each [`Kernel`] has one row in [`KERNELS`] giving its
//! name (`shaders/<name>.wgsl`, the CPU twin `cpu::<name>`), its WGSL source and its bind group
//! layout. The GPU pipelines, the shader checks (`shader.rs`, `tests/integration/shaders.rs`) and
//! the kernel timers ([`KernelTimes`]) all read this table, so a kernel cannot be misspelt in one
//! place and silently get another's (or an empty) layout.

/// One kernel, in the order a step runs them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Stimulation into this step's ring slot (`shaders/inject.wgsl`).
    Inject = 0,
    /// One neuron update, spike compaction and raster (`shaders/integrate.wgsl`).
    Integrate = 1,
    /// This step's spikes through the synapses into the ring (`shaders/deliver.wgsl`).
    Deliver = 2,
    /// Pad voltages (`shaders/readout.wgsl`).
    Readout = 3,
    /// STDP: depression at the presynaptic spikes arriving this step
    /// (`shaders/learn_arrivals.wgsl`). This and the other learn kernels run only where the
    /// network has `[plasticity.stdp]` on; they change no pad voltage of this step, so they
    /// follow `readout`.
    LearnArrivals = 4,
    /// STDP: potentiation at this step's spikes (`shaders/learn_spikes.wgsl`).
    LearnSpikes = 5,
    /// STDP: this step's excitatory spikes queued for their arrival
    /// (`shaders/learn_queue.wgsl`).
    LearnQueue = 6,
    /// Homeostatic scaling, on the last step of each period (`shaders/learn_scale.wgsl`).
    LearnScale = 7,
}

/// How a kernel binds a buffer (group 0, binding = index in [`KernelDef::bindings`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binding {
    Uniform,
    /// Uniform with a dynamic offset (the per-step parameters).
    UniformDynamic,
    StorageRead,
    StorageReadWrite,
}

/// A kernel's row of the table.
#[derive(Debug)]
pub struct KernelDef {
    pub kernel: Kernel,
    /// `shaders/<name>.wgsl` and the CPU function `cpu::<name>`.
    pub name: &'static str,
    /// The kernel's WGSL, without the prelude and `common.wgsl`.
    pub source: &'static str,
    /// Its bind group layout, binding 0 upwards; the shader tests hold the WGSL to it.
    pub bindings: &'static [Binding],
}

use Binding::{StorageRead as RO, StorageReadWrite as RW, Uniform as UNI, UniformDynamic as DYN};

/// The WGSL the learn kernels share (their `LearnParams` binding and the rule's functions),
/// before each one's own.
macro_rules! learn_source {
    ($file:literal) => {
        concat!(
            include_str!("../../shaders/learn_common.wgsl"),
            "\n",
            include_str!(concat!("../../shaders/", $file))
        )
    };
}

/// Every kernel, indexed by `Kernel as usize`.
pub const KERNELS: [KernelDef; 8] = [
    KernelDef {
        kernel: Kernel::Inject,
        name: "inject",
        source: include_str!("../../shaders/inject.wgsl"),
        // sim, stp, stim_amp, stim_entries, ring
        bindings: &[UNI, DYN, RO, RO, RW],
    },
    KernelDef {
        kernel: Kernel::Integrate,
        name: "integrate",
        source: include_str!("../../shaders/integrate.wgsl"),
        // sim, stp, neurons, state, ring, counters, spikes, raster, last_spike, decay_table,
        // cultures, gains
        bindings: &[UNI, DYN, RO, RW, RW, RW, RW, RW, RW, RO, RO, RO],
    },
    KernelDef {
        kernel: Kernel::Deliver,
        name: "deliver",
        source: include_str!("../../shaders/deliver.wgsl"),
        // sim, stp, counters, spikes, row_ptr, row_split, syn, weights, state, ring
        bindings: &[UNI, DYN, RO, RO, RO, RO, RO, RO, RO, RW],
    },
    KernelDef {
        kernel: Kernel::Readout,
        name: "readout",
        source: include_str!("../../shaders/readout.wgsl"),
        // sim, stp, state, readout_ptr, readout_entries, pad_out
        bindings: &[UNI, DYN, RO, RO, RO, RW],
    },
    KernelDef {
        kernel: Kernel::LearnArrivals,
        name: "learn_arrivals",
        source: learn_source!("learn_arrivals.wgsl"),
        // sim, stp, learn, neurons, syn, queue_count, queue, post, weights, pre
        bindings: &[UNI, DYN, RO, RO, RO, RO, RO, RO, RW, RW],
    },
    KernelDef {
        kernel: Kernel::LearnSpikes,
        name: "learn_spikes",
        source: learn_source!("learn_spikes.wgsl"),
        // sim, stp, learn, neurons, counters, spikes, in_ptr, in_syn, pre, weights, post,
        // rate, queue_count
        bindings: &[UNI, DYN, RO, RO, RO, RO, RO, RO, RO, RW, RW, RW, RW],
    },
    KernelDef {
        kernel: Kernel::LearnQueue,
        name: "learn_queue",
        source: learn_source!("learn_queue.wgsl"),
        // sim, stp, learn, counters, spikes, neurons, row_ptr, syn, queue_count, queue
        bindings: &[UNI, DYN, RO, RO, RO, RO, RO, RO, RW, RW],
    },
    KernelDef {
        kernel: Kernel::LearnScale,
        name: "learn_scale",
        source: learn_source!("learn_scale.wgsl"),
        // sim, stp, learn, neurons, in_ptr, in_syn, weights, rate
        bindings: &[UNI, DYN, RO, RO, RO, RO, RW, RW],
    },
];

impl Kernel {
    /// Every kernel, in the order a step runs them.
    pub const ALL: [Kernel; 8] = [
        Kernel::Inject,
        Kernel::Integrate,
        Kernel::Deliver,
        Kernel::Readout,
        Kernel::LearnArrivals,
        Kernel::LearnSpikes,
        Kernel::LearnQueue,
        Kernel::LearnScale,
    ];

    /// Whether this is one of the learn kernels (run only where the network learns).
    pub fn learns(self) -> bool {
        self as usize >= Kernel::LearnArrivals as usize
    }

    /// This kernel's row of [`KERNELS`].
    pub fn def(self) -> &'static KernelDef {
        &KERNELS[self as usize]
    }

    pub fn name(self) -> &'static str {
        self.def().name
    }

    pub fn source(self) -> &'static str {
        self.def().source
    }

    pub fn bindings(self) -> &'static [Binding] {
        self.def().bindings
    }
}

impl std::fmt::Display for Kernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A kernel name that is not in the table.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "no kernel `{0}`: the kernels are inject, integrate, deliver, readout, learn_arrivals, \
     learn_spikes, learn_queue and learn_scale"
)]
pub struct UnknownKernel(pub String);

impl std::str::FromStr for Kernel {
    type Err = UnknownKernel;
    fn from_str(s: &str) -> Result<Kernel, UnknownKernel> {
        KERNELS
            .iter()
            .find(|d| d.name == s)
            .map(|d| d.kernel)
            .ok_or_else(|| UnknownKernel(s.to_string()))
    }
}

/// Accumulated seconds per kernel: the CPU clock around each kernel function, or GPU timestamps
/// between dispatches. The four learn kernels are counted together, as `learn`.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct KernelTimes {
    pub inject: f64,
    pub integrate: f64,
    pub deliver: f64,
    pub readout: f64,
    pub learn: f64,
}

impl KernelTimes {
    /// The seconds of one kernel, to add to.
    pub fn get_mut(&mut self, kernel: Kernel) -> &mut f64 {
        match kernel {
            Kernel::Inject => &mut self.inject,
            Kernel::Integrate => &mut self.integrate,
            Kernel::Deliver => &mut self.deliver,
            Kernel::Readout => &mut self.readout,
            Kernel::LearnArrivals
            | Kernel::LearnSpikes
            | Kernel::LearnQueue
            | Kernel::LearnScale => &mut self.learn,
        }
    }

    pub fn get(&self, kernel: Kernel) -> f64 {
        match kernel {
            Kernel::Inject => self.inject,
            Kernel::Integrate => self.integrate,
            Kernel::Deliver => self.deliver,
            Kernel::Readout => self.readout,
            Kernel::LearnArrivals
            | Kernel::LearnSpikes
            | Kernel::LearnQueue
            | Kernel::LearnScale => self.learn,
        }
    }

    /// Each kernel's time since `earlier`, divided by `per` (e.g. simulated seconds).
    pub fn since(&self, earlier: &KernelTimes, per: f64) -> KernelTimes {
        let mut out = KernelTimes::default();
        for s in Kernel::ALL {
            *out.get_mut(s) = (self.get(s) - earlier.get(s)) / per;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_in_kernel_order_and_names_parse_back() {
        for (k, d) in KERNELS.iter().enumerate() {
            assert_eq!(d.kernel as usize, k);
            assert_eq!(d.name.parse::<Kernel>(), Ok(d.kernel));
        }
        assert!("intergrate".parse::<Kernel>().is_err());
    }
}

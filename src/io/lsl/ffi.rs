//! liblsl's C API, loaded at run time (`libloading`): the functions culturesim calls, each a
//! plain function pointer taken once from the library, which stays loaded for the process.
//!
//! Why at run time and not linked: liblsl is a C++ library (Boost, its own build) that no
//! Debian package ships; the `lsl` crate (0.1.1) vendors liblsl 1.13 and does not build on a
//! current glibc as it is. Loading the library where it is installed keeps the build free of
//! C++ and CMake, leaves culturesim working where no LSL is wanted, and uses the same current
//! liblsl (1.14 or later) as the Python peers: pylsl's wheel ships one. The C API used here
//! has been stable since liblsl 1.0; the version is checked at load.
//!
//! Where the library is looked for, in order: the file `CULTURESIM_LIBLSL` names, the file
//! `PYLSL_LIB` names (pylsl's own variable), then the system's search path (`liblsl.so.2`,
//! `liblsl.so`, `liblsl64.so`; `liblsl.dylib`; `lsl.dll`).

use std::ffi::{c_char, c_double, c_int, c_ulong, c_void};
use std::sync::OnceLock;

/// Opaque liblsl handles.
pub type Info = *mut c_void;
pub type Outlet = *mut c_void;
pub type Inlet = *mut c_void;
pub type Xml = *mut c_void;

/// liblsl's channel formats (`lsl_channel_format_t`).
pub const CF_FLOAT32: c_int = 1;
pub const CF_DOUBLE64: c_int = 2;
pub const CF_STRING: c_int = 3;
pub const CF_INT32: c_int = 4;
pub const CF_INT16: c_int = 5;
pub const CF_INT8: c_int = 6;
pub const CF_INT64: c_int = 7;

/// liblsl's error codes (`lsl_error_code_t`).
pub const ERR_TIMEOUT: c_int = -1;
pub const ERR_LOST: c_int = -2;

/// The oldest liblsl accepted (1.14: the first with the current inlet/outlet semantics and
/// the 1.x protocol 110 that pylsl 1.18 speaks).
pub const MIN_VERSION: c_int = 114;

macro_rules! lsl_api {
    ($( $name:ident : fn($($arg:ty),*) $(-> $ret:ty)? ;)*) => {
        /// The loaded library's functions.
        #[allow(non_snake_case, reason = "liblsl's own names")]
        pub struct Api {
            $( pub $name: unsafe extern "C" fn($($arg),*) $(-> $ret)?, )*
            /// Where the library was loaded from.
            pub path: String,
            /// `lsl_library_version()` (e.g. 118 for 1.18).
            pub version: c_int,
            _lib: libloading::Library,
        }

        impl Api {
            fn load(lib: libloading::Library, path: String) -> Result<Api, String> {
                // SAFETY: each symbol is looked up by its C name and given the signature of
                // liblsl's header (lsl_c.h); the library is kept in the struct, so the
                // pointers stay valid as long as it lives (the process: it is never unloaded).
                unsafe {
                    $(
                        let $name = *lib
                            .get::<unsafe extern "C" fn($($arg),*) $(-> $ret)?>(
                                concat!(stringify!($name), "\0").as_bytes(),
                            )
                            .map_err(|e| format!("{path}: no {}: {e}", stringify!($name)))?;
                    )*
                    let mut api = Api { $($name,)* path, version: 0, _lib: lib };
                    api.version = (api.lsl_library_version)();
                    Ok(api)
                }
            }
        }
    };
}

lsl_api! {
    lsl_library_version: fn() -> c_int;
    lsl_local_clock: fn() -> c_double;
    lsl_create_streaminfo: fn(*const c_char, *const c_char, c_int, c_double, c_int, *const c_char) -> Info;
    lsl_destroy_streaminfo: fn(Info);
    lsl_get_name: fn(Info) -> *const c_char;
    lsl_get_type: fn(Info) -> *const c_char;
    lsl_get_source_id: fn(Info) -> *const c_char;
    lsl_get_channel_count: fn(Info) -> c_int;
    lsl_get_nominal_srate: fn(Info) -> c_double;
    lsl_get_channel_format: fn(Info) -> c_int;
    lsl_get_desc: fn(Info) -> Xml;
    lsl_first_child: fn(Xml) -> Xml;
    lsl_next_sibling: fn(Xml) -> Xml;
    lsl_child: fn(Xml, *const c_char) -> Xml;
    lsl_empty: fn(Xml) -> c_int;
    lsl_name: fn(Xml) -> *const c_char;
    lsl_child_value: fn(Xml) -> *const c_char;
    lsl_child_value_n: fn(Xml, *const c_char) -> *const c_char;
    lsl_append_child: fn(Xml, *const c_char) -> Xml;
    lsl_append_child_value: fn(Xml, *const c_char, *const c_char) -> Xml;
    lsl_create_outlet: fn(Info, c_int, c_int) -> Outlet;
    lsl_destroy_outlet: fn(Outlet);
    lsl_have_consumers: fn(Outlet) -> c_int;
    lsl_wait_for_consumers: fn(Outlet, c_double) -> c_int;
    lsl_push_chunk_ftnp: fn(Outlet, *const f32, c_ulong, *const c_double, c_int) -> c_int;
    lsl_push_sample_strtp: fn(Outlet, *const *const c_char, c_double, c_int) -> c_int;
    lsl_resolve_byprop: fn(*mut Info, u32, *const c_char, *const c_char, c_int, c_double) -> c_int;
    lsl_create_inlet: fn(Info, c_int, c_int, c_int) -> Inlet;
    lsl_destroy_inlet: fn(Inlet);
    lsl_get_fullinfo: fn(Inlet, c_double, *mut c_int) -> Info;
    lsl_open_stream: fn(Inlet, c_double, *mut c_int);
    lsl_time_correction: fn(Inlet, c_double, *mut c_int) -> c_double;
    lsl_samples_available: fn(Inlet) -> u32;
    lsl_pull_chunk_f: fn(Inlet, *mut f32, *mut c_double, c_ulong, c_ulong, c_double, *mut c_int) -> c_ulong;
    lsl_pull_sample_f: fn(Inlet, *mut f32, c_int, c_double, *mut c_int) -> c_double;
    lsl_pull_sample_str: fn(Inlet, *mut *mut c_char, c_int, c_double, *mut c_int) -> c_double;
    lsl_destroy_string: fn(*mut c_char);
}

/// The names tried on the system's library search path.
const SYSTEM_NAMES: &[&str] = if cfg!(target_os = "macos") {
    &["liblsl.dylib", "liblsl64.dylib"]
} else if cfg!(windows) {
    &["lsl.dll", "liblsl64.dll"]
} else {
    &["liblsl.so.2", "liblsl.so", "liblsl64.so"]
};

/// How to get a liblsl, for the error when none is found.
pub const HOW_TO_GET: &str = "install liblsl (the labstreaminglayer releases ship packages), or \
    `pip install pylsl` (its wheel carries liblsl in pylsl/lib/) and point CULTURESIM_LIBLSL at \
    that liblsl.so";

fn open() -> Result<Api, String> {
    let mut tried = Vec::new();
    for var in ["CULTURESIM_LIBLSL", "PYLSL_LIB"] {
        if let Some(path) = std::env::var_os(var) {
            let shown = std::path::Path::new(&path).display().to_string();
            // SAFETY: loading liblsl runs its static initialisers, which only set up its own
            // state (no global process changes).
            return match unsafe { libloading::Library::new(&path) } {
                Ok(lib) => Api::load(lib, shown),
                Err(e) => Err(format!("{var}={shown}: {e}")),
            };
        }
    }
    for name in SYSTEM_NAMES {
        // SAFETY: as above.
        match unsafe { libloading::Library::new(name) } {
            Ok(lib) => return Api::load(lib, (*name).to_string()),
            Err(e) => tried.push(format!("{name} ({e})")),
        }
    }
    Err(format!(
        "no liblsl found (CULTURESIM_LIBLSL and PYLSL_LIB unset; tried {}): {HOW_TO_GET}",
        tried.join(", ")
    ))
}

static API: OnceLock<Result<Api, String>> = OnceLock::new();

/// The library, loaded on first use; the reason it could not be, as text.
pub fn api() -> Result<&'static Api, String> {
    let api = API.get_or_init(|| {
        let api = open()?;
        if api.version < MIN_VERSION {
            return Err(format!(
                "{} is liblsl {}.{}: culturesim needs {}.{} or later ({HOW_TO_GET})",
                api.path,
                api.version / 100,
                api.version % 100,
                MIN_VERSION / 100,
                MIN_VERSION % 100
            ));
        }
        Ok(api)
    });
    api.as_ref().map_err(Clone::clone)
}

//! Lab Streaming Layer: culturesim as a device on a lab's stream network.
//!
//! - [`publish`]: `--lsl NAME` publishes the electrode signal (`NAME`, the readout's rate or
//!   decimated, µV, channel labels, units and positions in the stream's description), a
//!   marker stream of detected spikes, network bursts and stimulation (`NAME-markers`) and the
//!   decoder's commands (`NAME-commands`).
//! - [`stim`]: `--lsl-stim NAME` takes stimulation commands (JSON strings on a marker stream)
//!   from any LSL program, answers each on `…-markers` (accepted, with its latency, or refused
//!   with the reason) and injects the pulses at their pads.
//! - [`source`]: `loop --source lsl:NAME` reads a live multi-channel stream from a real
//!   acquisition system into the backend instead of the simulator.
//!
//! Below them, safe handles over liblsl's C API ([`ffi`], loaded at run time): [`StreamInfo`],
//! [`Outlet`], [`Inlet`], [`resolve`] and [`local_clock`]. liblsl's handles are thread safe
//! (its C API documents every call as such), so the handles are `Send`.

pub mod ffi;
mod inlet;
pub mod publish;
pub mod source;
pub mod stim;

pub use inlet::{Inlet, resolve};

use std::ffi::{CStr, CString, c_char, c_int};

/// Why an LSL stream could not be set up or used; names the stream.
#[derive(Debug, thiserror::Error)]
pub enum LslError {
    /// liblsl could not be loaded (where it was looked for, and how to get one).
    #[error("LSL: {0}")]
    Library(String),
    /// A name, type or description value holds a NUL byte.
    #[error("LSL stream {stream}: {what} holds a NUL byte")]
    Nul { stream: String, what: &'static str },
    /// liblsl refused to create the stream info, outlet or inlet.
    #[error("LSL stream {stream}: liblsl could not create the {what}")]
    Create { stream: String, what: &'static str },
    /// No stream of that name answered on the network within the timeout.
    #[error(
        "LSL stream {stream}: no stream of that name found within {timeout_s} s (is its outlet \
         running, on this machine or a peer liblsl can reach?)"
    )]
    NotFound { stream: String, timeout_s: f64 },
    /// The stream was lost (its outlet went away) or timed out while reading.
    #[error("LSL stream {stream}: {what}")]
    Lost { stream: String, what: String },
    /// The stream is not what the reader needs (format, rate, channels).
    #[error("LSL stream {stream}: {what}")]
    Unfit { stream: String, what: String },
}

fn api() -> Result<&'static ffi::Api, LslError> {
    ffi::api().map_err(LslError::Library)
}

/// Whether liblsl can be loaded here (and why not).
pub fn available() -> Result<String, String> {
    ffi::api().map(|a| {
        format!(
            "liblsl {}.{} ({})",
            a.version / 100,
            a.version % 100,
            a.path
        )
    })
}

/// liblsl's clock (s): the clock every LSL timestamp is on (monotonic, shared by the
/// processes of a machine).
pub fn local_clock() -> Result<f64, LslError> {
    let a = api()?;
    // SAFETY: no arguments; liblsl's clock.
    Ok(unsafe { (a.lsl_local_clock)() })
}

fn cstring(s: &str, stream: &str, what: &'static str) -> Result<CString, LslError> {
    CString::new(s).map_err(|_| LslError::Nul {
        stream: stream.to_string(),
        what,
    })
}

/// A C string liblsl owns, as text (empty for null).
fn text(p: *const c_char) -> String {
    if p.is_null() {
        return String::new();
    }
    // SAFETY: liblsl returns NUL-terminated strings that live as long as their owner (the
    // info or element it was read from), which outlives this copy.
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}

/// The channel format of a stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Float32,
    Double64,
    String,
    Int32,
    Int16,
    Int8,
    Int64,
    Undefined,
}

impl Format {
    fn code(self) -> c_int {
        match self {
            Format::Float32 => ffi::CF_FLOAT32,
            Format::Double64 => ffi::CF_DOUBLE64,
            Format::String => ffi::CF_STRING,
            Format::Int32 => ffi::CF_INT32,
            Format::Int16 => ffi::CF_INT16,
            Format::Int8 => ffi::CF_INT8,
            Format::Int64 => ffi::CF_INT64,
            Format::Undefined => 0,
        }
    }

    fn from_code(c: c_int) -> Format {
        match c {
            ffi::CF_FLOAT32 => Format::Float32,
            ffi::CF_DOUBLE64 => Format::Double64,
            ffi::CF_STRING => Format::String,
            ffi::CF_INT32 => Format::Int32,
            ffi::CF_INT16 => Format::Int16,
            ffi::CF_INT8 => Format::Int8,
            ffi::CF_INT64 => Format::Int64,
            _ => Format::Undefined,
        }
    }

    /// Whether samples of this format can be read as numbers.
    pub fn numeric(self) -> bool {
        !matches!(self, Format::String | Format::Undefined)
    }
}

/// A stream's description: name, type, channels, rate, format, source id and the XML `desc`.
pub struct StreamInfo {
    a: &'static ffi::Api,
    ptr: ffi::Info,
    name: String,
}

// SAFETY: liblsl's stream info objects may be used from any thread (one at a time, which
// `&mut`/ownership guarantees here).
unsafe impl Send for StreamInfo {}

impl StreamInfo {
    /// A new stream's info. `rate_hz` 0 is an irregular stream (markers).
    pub fn new(
        name: &str,
        kind: &str,
        channels: usize,
        rate_hz: f64,
        format: Format,
        source_id: &str,
    ) -> Result<StreamInfo, LslError> {
        let a = api()?;
        let (n, k, s) = (
            cstring(name, name, "the name")?,
            cstring(kind, name, "the type")?,
            cstring(source_id, name, "the source id")?,
        );
        // SAFETY: valid C strings for the call's duration; liblsl copies them.
        let ptr = unsafe {
            (a.lsl_create_streaminfo)(
                n.as_ptr(),
                k.as_ptr(),
                channels as c_int,
                rate_hz,
                format.code(),
                s.as_ptr(),
            )
        };
        if ptr.is_null() {
            return Err(LslError::Create {
                stream: name.to_string(),
                what: "stream info",
            });
        }
        Ok(StreamInfo {
            a,
            ptr,
            name: name.to_string(),
        })
    }

    fn from_raw(a: &'static ffi::Api, ptr: ffi::Info) -> StreamInfo {
        // SAFETY: a valid info handle from liblsl.
        let name = text(unsafe { (a.lsl_get_name)(ptr) });
        StreamInfo { a, ptr, name }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn kind(&self) -> String {
        // SAFETY: a valid handle.
        text(unsafe { (self.a.lsl_get_type)(self.ptr) })
    }

    pub fn source_id(&self) -> String {
        // SAFETY: a valid handle.
        text(unsafe { (self.a.lsl_get_source_id)(self.ptr) })
    }

    pub fn channels(&self) -> usize {
        // SAFETY: a valid handle.
        unsafe { (self.a.lsl_get_channel_count)(self.ptr) }.max(0) as usize
    }

    pub fn rate_hz(&self) -> f64 {
        // SAFETY: a valid handle.
        unsafe { (self.a.lsl_get_nominal_srate)(self.ptr) }
    }

    pub fn format(&self) -> Format {
        // SAFETY: a valid handle.
        Format::from_code(unsafe { (self.a.lsl_get_channel_format)(self.ptr) })
    }

    /// The root of the description (`desc`), to add to or read.
    pub fn desc(&mut self) -> Element<'_> {
        // SAFETY: a valid handle; the element lives as long as the info.
        let ptr = unsafe { (self.a.lsl_get_desc)(self.ptr) };
        Element {
            a: self.a,
            ptr,
            stream: &self.name,
            _info: std::marker::PhantomData,
        }
    }

    /// The channels' labels and units from `desc/channels/channel/{label, unit}` (the XDF
    /// convention); empty strings where a channel has none, an empty list without `channels`.
    pub fn channel_labels(&mut self) -> Vec<(String, String)> {
        let mut out = Vec::new();
        let channels = self.desc().child("channels");
        let Some(channels) = channels else {
            return out;
        };
        let mut ch = channels.first_child();
        while let Some(c) = ch {
            if c.name() == "channel" {
                out.push((c.child_value("label"), c.child_value("unit")));
            }
            ch = c.next_sibling();
        }
        out
    }
}

impl std::fmt::Debug for StreamInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamInfo")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl Drop for StreamInfo {
    fn drop(&mut self) {
        // SAFETY: the handle is ours and not used after this.
        unsafe { (self.a.lsl_destroy_streaminfo)(self.ptr) }
    }
}

/// An element of a stream's XML description.
#[derive(Clone, Copy)]
pub struct Element<'a> {
    a: &'static ffi::Api,
    ptr: ffi::Xml,
    stream: &'a str,
    _info: std::marker::PhantomData<&'a mut StreamInfo>,
}

impl<'a> Element<'a> {
    fn wrap(&self, ptr: ffi::Xml) -> Option<Element<'a>> {
        // SAFETY: liblsl returns an "empty" element (never null) where none exists.
        let empty = ptr.is_null() || unsafe { (self.a.lsl_empty)(ptr) } != 0;
        (!empty).then_some(Element {
            a: self.a,
            ptr,
            stream: self.stream,
            _info: std::marker::PhantomData,
        })
    }

    /// Append a child element `name`; returns it.
    pub fn append(&self, name: &str) -> Result<Element<'a>, LslError> {
        let n = cstring(name, self.stream, "a description element's name")?;
        // SAFETY: a valid element and C string.
        let p = unsafe { (self.a.lsl_append_child)(self.ptr, n.as_ptr()) };
        self.wrap(p).ok_or_else(|| LslError::Create {
            stream: self.stream.to_string(),
            what: "description element",
        })
    }

    /// Append `<name>value</name>`; returns self (to chain).
    pub fn value(&self, name: &str, value: &str) -> Result<Element<'a>, LslError> {
        let n = cstring(name, self.stream, "a description element's name")?;
        let v = cstring(value, self.stream, "a description value")?;
        // SAFETY: a valid element and C strings (copied by liblsl).
        unsafe { (self.a.lsl_append_child_value)(self.ptr, n.as_ptr(), v.as_ptr()) };
        Ok(*self)
    }

    pub fn child(&self, name: &str) -> Option<Element<'a>> {
        let n = CString::new(name).ok()?;
        // SAFETY: a valid element and C string.
        self.wrap(unsafe { (self.a.lsl_child)(self.ptr, n.as_ptr()) })
    }

    pub fn first_child(&self) -> Option<Element<'a>> {
        // SAFETY: a valid element.
        self.wrap(unsafe { (self.a.lsl_first_child)(self.ptr) })
    }

    pub fn next_sibling(&self) -> Option<Element<'a>> {
        // SAFETY: a valid element.
        self.wrap(unsafe { (self.a.lsl_next_sibling)(self.ptr) })
    }

    pub fn name(&self) -> String {
        // SAFETY: a valid element.
        text(unsafe { (self.a.lsl_name)(self.ptr) })
    }

    /// The text of child `name` (empty where there is none).
    pub fn child_value(&self, name: &str) -> String {
        let Ok(n) = CString::new(name) else {
            return String::new();
        };
        // SAFETY: a valid element and C string.
        text(unsafe { (self.a.lsl_child_value_n)(self.ptr, n.as_ptr()) })
    }

    /// The element's own text.
    pub fn text(&self) -> String {
        // SAFETY: a valid element.
        text(unsafe { (self.a.lsl_child_value)(self.ptr) })
    }
}

/// A stream this process publishes.
pub struct Outlet {
    a: &'static ffi::Api,
    ptr: ffi::Outlet,
    name: String,
    channels: usize,
}

// SAFETY: liblsl outlets are thread safe (every call may come from any thread).
unsafe impl Send for Outlet {}
// SAFETY: as above.
unsafe impl Sync for Outlet {}

impl Outlet {
    /// Open the outlet: the stream is discoverable from now. `chunk_size` samples per network
    /// chunk (0: as pushed), `max_buffered_s` seconds kept for a slow consumer (irregular
    /// streams: hundreds of samples).
    pub fn new(
        info: &StreamInfo,
        chunk_size: usize,
        max_buffered_s: u32,
    ) -> Result<Outlet, LslError> {
        let a = api()?;
        // SAFETY: a valid info; liblsl copies it.
        let ptr = unsafe {
            (a.lsl_create_outlet)(info.ptr, chunk_size as c_int, max_buffered_s as c_int)
        };
        if ptr.is_null() {
            return Err(LslError::Create {
                stream: info.name.clone(),
                what: "outlet",
            });
        }
        Ok(Outlet {
            a,
            ptr,
            name: info.name.clone(),
            channels: info.channels(),
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Whether any inlet is connected.
    pub fn have_consumers(&self) -> bool {
        // SAFETY: a valid outlet.
        unsafe { (self.a.lsl_have_consumers)(self.ptr) != 0 }
    }

    /// Wait up to `timeout_s` for an inlet to connect; whether one did.
    pub fn wait_for_consumers(&self, timeout_s: f64) -> bool {
        // SAFETY: a valid outlet.
        unsafe { (self.a.lsl_wait_for_consumers)(self.ptr, timeout_s) != 0 }
    }

    /// Push whole samples (`data`: sample-major, `channels` values each), one timestamp per
    /// sample, sent at once.
    pub fn push_chunk(&self, data: &[f32], stamps: &[f64]) -> Result<(), LslError> {
        if data.is_empty() {
            return Ok(());
        }
        if self.channels == 0 || data.len() != stamps.len() * self.channels {
            return Err(LslError::Unfit {
                stream: self.name.clone(),
                what: format!(
                    "a chunk of {} values with {} timestamps does not fit {} channels",
                    data.len(),
                    stamps.len(),
                    self.channels
                ),
            });
        }
        // SAFETY: `data` holds stamps.len() whole samples, `stamps` one per sample.
        let ec = unsafe {
            (self.a.lsl_push_chunk_ftnp)(
                self.ptr,
                data.as_ptr(),
                data.len() as std::ffi::c_ulong,
                stamps.as_ptr(),
                1,
            )
        };
        match ec {
            0 => Ok(()),
            e => Err(LslError::Lost {
                stream: self.name.clone(),
                what: format!("pushing a chunk failed (liblsl error {e})"),
            }),
        }
    }

    /// Push one string sample (a one-channel marker stream) at `stamp`, sent at once.
    pub fn push_str(&self, s: &str, stamp: f64) -> Result<(), LslError> {
        let c = cstring(s, &self.name, "a marker")?;
        let one = [c.as_ptr()];
        // SAFETY: one valid C string for the stream's one channel.
        let ec = unsafe { (self.a.lsl_push_sample_strtp)(self.ptr, one.as_ptr(), stamp, 1) };
        match ec {
            0 => Ok(()),
            e => Err(LslError::Lost {
                stream: self.name.clone(),
                what: format!("pushing a marker failed (liblsl error {e})"),
            }),
        }
    }
}

impl Drop for Outlet {
    fn drop(&mut self) {
        // SAFETY: ours, not used after.
        unsafe { (self.a.lsl_destroy_outlet)(self.ptr) }
    }
}

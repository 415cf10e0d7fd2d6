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
pub mod publish;
pub mod source;
pub mod stim;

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

/// The first stream named `name` on the network, waiting up to `timeout_s`.
pub fn resolve(name: &str, timeout_s: f64) -> Result<StreamInfo, LslError> {
    let a = api()?;
    let prop = cstring("name", name, "the property")?;
    let value = cstring(name, name, "the name")?;
    let mut found: [ffi::Info; 1] = [std::ptr::null_mut()];
    // SAFETY: a buffer of one handle; liblsl fills at most that many.
    let n = unsafe {
        (a.lsl_resolve_byprop)(
            found.as_mut_ptr(),
            1,
            prop.as_ptr(),
            value.as_ptr(),
            1,
            timeout_s,
        )
    };
    if n < 1 || found[0].is_null() {
        return Err(LslError::NotFound {
            stream: name.to_string(),
            timeout_s,
        });
    }
    Ok(StreamInfo::from_raw(a, found[0]))
}

/// A stream this process reads.
pub struct Inlet {
    a: &'static ffi::Api,
    ptr: ffi::Inlet,
    name: String,
}

// SAFETY: liblsl inlets are thread safe.
unsafe impl Send for Inlet {}

fn check(ec: c_int, stream: &str, what: &str) -> Result<(), LslError> {
    match ec {
        0 => Ok(()),
        ffi::ERR_TIMEOUT => Err(LslError::Lost {
            stream: stream.to_string(),
            what: format!("{what}: timed out"),
        }),
        ffi::ERR_LOST => Err(LslError::Lost {
            stream: stream.to_string(),
            what: format!("{what}: the stream was lost (its outlet went away)"),
        }),
        e => Err(LslError::Lost {
            stream: stream.to_string(),
            what: format!("{what}: liblsl error {e}"),
        }),
    }
}

impl Inlet {
    /// Connect to a resolved stream: `max_buflen_s` seconds buffered (regular streams; ×100
    /// samples for irregular ones), opened within `timeout_s`. With `recover`, a source that
    /// restarts (same source id) is rejoined and reads only time out meanwhile; without, a
    /// lost source is an error.
    pub fn open(
        info: &StreamInfo,
        max_buflen_s: u32,
        timeout_s: f64,
        recover: bool,
    ) -> Result<Inlet, LslError> {
        let inlet = Inlet::create(info, max_buflen_s, recover)?;
        inlet.open_stream(timeout_s)?;
        Ok(inlet)
    }

    /// [`Inlet::open`] without connecting the data feed yet ([`Inlet::open_stream`]): the
    /// description and the clock offset can be had first, so that no sample waits meanwhile.
    pub fn create(info: &StreamInfo, max_buflen_s: u32, recover: bool) -> Result<Inlet, LslError> {
        let a = api()?;
        // SAFETY: a valid info; liblsl copies it.
        let ptr =
            unsafe { (a.lsl_create_inlet)(info.ptr, max_buflen_s as c_int, 0, recover as c_int) };
        if ptr.is_null() {
            return Err(LslError::Create {
                stream: info.name.clone(),
                what: "inlet",
            });
        }
        Ok(Inlet {
            a,
            ptr,
            name: info.name.clone(),
        })
    }

    /// Connect the data feed (samples are buffered from now), within `timeout_s`.
    pub fn open_stream(&self, timeout_s: f64) -> Result<(), LslError> {
        let mut ec = 0;
        // SAFETY: a valid inlet.
        unsafe { (self.a.lsl_open_stream)(self.ptr, timeout_s, &mut ec) };
        check(ec, &self.name, "opening the stream")
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The stream's full info, its description included.
    pub fn info(&self, timeout_s: f64) -> Result<StreamInfo, LslError> {
        let mut ec = 0;
        // SAFETY: a valid inlet; the returned info is ours to destroy.
        let p = unsafe { (self.a.lsl_get_fullinfo)(self.ptr, timeout_s, &mut ec) };
        check(ec, &self.name, "reading the stream's description")?;
        if p.is_null() {
            return Err(LslError::Create {
                stream: self.name.clone(),
                what: "full stream info",
            });
        }
        Ok(StreamInfo::from_raw(self.a, p))
    }

    /// The offset (s) to add to this stream's timestamps to put them on this machine's
    /// [`local_clock`].
    pub fn time_correction(&self, timeout_s: f64) -> Result<f64, LslError> {
        let mut ec = 0;
        // SAFETY: a valid inlet.
        let c = unsafe { (self.a.lsl_time_correction)(self.ptr, timeout_s, &mut ec) };
        check(ec, &self.name, "measuring the clock offset")?;
        Ok(c)
    }

    /// Samples waiting in the inlet's buffer.
    pub fn available(&self) -> usize {
        // SAFETY: a valid inlet.
        unsafe { (self.a.lsl_samples_available)(self.ptr) as usize }
    }

    /// Pull one sample into `data` (the stream's channels), waiting up to `timeout_s` for it
    /// (returning as soon as it has arrived); its timestamp, or `None` on timeout.
    pub fn pull_sample(&self, data: &mut [f32], timeout_s: f64) -> Result<Option<f64>, LslError> {
        let mut ec = 0;
        // SAFETY: `data` holds `data.len()` floats; liblsl writes at most that many.
        let t = unsafe {
            (self.a.lsl_pull_sample_f)(
                self.ptr,
                data.as_mut_ptr(),
                data.len() as c_int,
                timeout_s,
                &mut ec,
            )
        };
        match ec {
            0 => Ok((t != 0.0).then_some(t)),
            ffi::ERR_TIMEOUT => Ok(None),
            e => {
                check(e, &self.name, "reading a sample")?;
                Ok(None)
            }
        }
    }

    /// Pull the whole samples waiting (at most `stamps.len()`) into `data` (room for
    /// `stamps.len()` samples × the channels) without waiting: liblsl's chunk pull with a
    /// timeout waits for the buffer to fill, so the waiting is left to [`Inlet::pull_sample`].
    /// The number of samples pulled.
    pub fn pull_chunk(&self, data: &mut [f32], stamps: &mut [f64]) -> Result<usize, LslError> {
        let timeout_s = 0.0;
        let mut ec = 0;
        // SAFETY: the buffers' lengths are given; liblsl writes whole samples within them.
        let n = unsafe {
            (self.a.lsl_pull_chunk_f)(
                self.ptr,
                data.as_mut_ptr(),
                stamps.as_mut_ptr(),
                data.len() as std::ffi::c_ulong,
                stamps.len() as std::ffi::c_ulong,
                timeout_s,
                &mut ec,
            )
        };
        match ec {
            0 | ffi::ERR_TIMEOUT => {}
            e => check(e, &self.name, "reading samples")?,
        }
        let channels = data.len() / stamps.len().max(1);
        Ok(n as usize / channels.max(1))
    }

    /// Pull one string sample (a one-channel marker stream), waiting up to `timeout_s`: the
    /// text and its timestamp, or `None` on timeout.
    pub fn pull_str(&self, timeout_s: f64) -> Result<Option<(String, f64)>, LslError> {
        let a = self.a;
        let mut buf: [*mut c_char; 1] = [std::ptr::null_mut()];
        let mut ec = 0;
        // SAFETY: room for one string pointer, which liblsl allocates and we free.
        let t =
            unsafe { (a.lsl_pull_sample_str)(self.ptr, buf.as_mut_ptr(), 1, timeout_s, &mut ec) };
        let s = if buf[0].is_null() {
            None
        } else {
            let s = text(buf[0]);
            // SAFETY: allocated by liblsl for this call.
            unsafe { (a.lsl_destroy_string)(buf[0]) };
            Some(s)
        };
        match ec {
            0 => Ok(if t == 0.0 { None } else { s.map(|s| (s, t)) }),
            ffi::ERR_TIMEOUT => Ok(None),
            e => {
                check(e, &self.name, "reading a marker")?;
                Ok(None)
            }
        }
    }
}

impl Drop for Inlet {
    fn drop(&mut self) {
        // SAFETY: ours, not used after.
        unsafe { (self.a.lsl_destroy_inlet)(self.ptr) }
    }
}

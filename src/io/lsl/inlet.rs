//! Reading streams: [`resolve`] a stream by name, and an [`Inlet`] on it (the stimulation
//! inlet's commands, a live source's samples).

use std::ffi::{c_char, c_int};

use super::{LslError, StreamInfo, api, cstring, ffi, text};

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
    /// [`local_clock`](super::local_clock).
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

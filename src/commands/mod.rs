//! What each command does, as thin drivers over [`crate::session`]: [`run`] (a scene's schedule,
//! headless), [`replay`] (an LVM recording through the backend), [`closed_loop`] (camera →
//! culture → arm), [`live_source`] (the same loop on a real dish's LSL stream), [`mod@bench`] (engine speed over neuron counts), [`arm`] (Manus ARM bring-up).

pub mod arm;
pub mod bench;
pub mod closed_loop;
pub mod live_source;
pub mod replay;
pub mod run;

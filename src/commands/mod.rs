//! What each command does, as thin drivers over [`crate::session`]: [`run`] (a scene's schedule,
//! headless), [`replay`] (an LVM recording through the backend), [`closed_loop`] (camera →
//! culture → arm), [`mod@bench`] (engine speed over neuron counts), [`arm`] (Manus ARM bring-up).

pub mod arm;
pub mod bench;
pub mod closed_loop;
pub mod replay;
pub mod run;

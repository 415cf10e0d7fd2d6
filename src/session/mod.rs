//! The session layer: one rig (culture → network → engine → dish states → backend → sinks),
//! built once and stepped the same way for every command.

//! Drivers: what consumes the decoder's commands. [`arm`] is the `Arm` interface and the
//! simulated 6-DOF arm (the headless default); the Manus ARM over CAN is a later issue.

pub mod arm;

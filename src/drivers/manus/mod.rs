//! The Manus ARM over CAN (not built yet: see the README's status).

use super::{ArmChoice, ArmOptions};
use crate::scene::Scene;

/// Open the Manus driver for `choice` (`ManusSim` or `Manus`).
pub fn open(
    _choice: &ArmChoice,
    _scene: &Scene,
    _opts: &ArmOptions,
) -> anyhow::Result<Box<dyn super::arm::Arm>> {
    anyhow::bail!("the Manus ARM driver is not built yet")
}

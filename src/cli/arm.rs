//! `culturesim arm`: bring-up commands for a Manus ARM (not built yet).

use std::process::ExitCode;

use clap::Args;

/// Arguments of `culturesim arm`.
#[derive(Debug, Args)]
pub struct ArmArgs {
    /// SocketCAN interface, e.g. can0.
    #[arg(long, value_name = "IFACE")]
    pub can: String,
}

/// Run `culturesim arm`.
pub fn main(_args: &ArmArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("the Manus ARM driver is not built yet")
}

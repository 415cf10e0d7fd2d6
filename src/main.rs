//! The `culturesim` binary: everything lives in the library's `cli` module.

fn main() -> std::process::ExitCode {
    culturesim::cli::main()
}

//! The `wisp` command line: a thin user of the library.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "wisp",
    version,
    about = "Target-driven smoke on the GPU, every stage a WGSL kernel with a CPU twin"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the adapters wgpu finds, the one wisp would use, and the limits and
    /// features that matter to wisp.
    Info,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Info => {
            print!("{}", wisp::info::report());
            ExitCode::SUCCESS
        }
    }
}

//! The `wisp` command line; its code is [`wisp::cli`], beside the crate-private
//! modules only it uses.

fn main() -> std::process::ExitCode {
    wisp::cli::main()
}

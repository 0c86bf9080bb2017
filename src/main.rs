//! The `penumbra` command: argument parsing and subcommands live in `cli`.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}

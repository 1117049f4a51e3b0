//! The `told` binary: the command line of `told_cli`.

fn main() -> std::process::ExitCode {
    std::process::ExitCode::from(told_cli::main_with_args(std::env::args_os().collect()))
}

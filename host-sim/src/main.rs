//! The `qipp` binary.
fn main() {
    std::process::exit(qipp_sim::cli::main_with_args(std::env::args_os()));
}

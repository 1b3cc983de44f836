//! The `mamic` binary: parses the command line, runs it, and turns errors into a
//! one-line message and a non-zero exit (no panic backtrace).
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    match mamic_cli::run(mamic_cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

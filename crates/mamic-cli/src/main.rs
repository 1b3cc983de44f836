//! The `mamic` binary: parses the command line, runs it, and turns errors into a
//! one-line message and a non-zero exit (no panic backtrace).
use clap::Parser;
use std::process::ExitCode;

/// mimalloc instead of glibc malloc: Rapier allocates every physics step, and glibc's
/// arenas made two env threads contend (see docs/benchmarks.md, simulation speed).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Rust ignores SIGPIPE, so `mamic bench experts | head` would panic on the closed pipe;
/// with the default action the process ends quietly there, like other Unix tools.
#[cfg(unix)]
fn die_quietly_on_closed_pipe() {
    extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    const SIGPIPE: i32 = 13;
    const SIG_DFL: usize = 0;
    // SAFETY: called first thing in main, before any other thread exists.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

fn main() -> ExitCode {
    #[cfg(unix)]
    die_quietly_on_closed_pipe();
    match mamic_cli::run(mamic_cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, as anyhow's `{:#}`, but without a cause that
/// the message already ends with: errors that show their io error in their own message
/// (`cannot write X: {source}`) also report it as their source.
fn one_line(error: &anyhow::Error) -> String {
    let mut line = error.to_string();
    for cause in error.chain().skip(1) {
        let cause = cause.to_string();
        if !line.ends_with(&cause) {
            line = format!("{line}: {cause}");
        }
    }
    line
}

//! `pipeslice`: the command line. It parses the arguments and dispatches to a subcommand
//! ([`commands`]), which calls the library; output files are written atomically ([`output`]).
//! Errors map to exit codes: 0 success, 1 the model, profile or output cannot be used, 2 usage,
//! 130 interrupted.

mod args;
mod commands;
mod output;
mod progress;

use anyhow::Result;
use args::{Cli, Command};
use clap::Parser;
use output::PENDING;
use std::io::Write;
use std::process::ExitCode;

/// The system allocator, with large blocks in transparent huge pages on Linux (issue 12: a
/// third fewer page faults' kernel time and 6-8 % off a 50k job; see `pipeslice_alloc`).
#[global_allocator]
static ALLOC: pipeslice_alloc::HugePageAlloc = pipeslice_alloc::HugePageAlloc;

fn main() -> ExitCode {
    let cli = Cli::parse();
    // An interrupt never leaves a partial output (the rename is atomic), and this removes the
    // temporary file too. Failing to install the handler only loses that clean-up.
    let _ = ctrlc::set_handler(|| {
        if let Ok(mut p) = PENDING.lock() {
            if let Some(path) = p.take() {
                let _ = std::fs::remove_file(path);
            }
        }
        eprintln!("interrupted: nothing was written");
        std::process::exit(130);
    });
    // warnings of a job that then fails are printed after its error, so the first line of
    // stderr is always the `error:` line
    let mut warnings: Vec<String> = Vec::new();
    match run(cli, &mut warnings) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let mut err = std::io::stderr().lock();
            // The innermost cause says what is wrong and how to fix it: it goes first, on one
            // line; the contexts (which file, which step) follow as details.
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            let _ = writeln!(
                err,
                "error: {}",
                chain.last().map(String::as_str).unwrap_or("unknown error")
            );
            for context in chain.iter().rev().skip(1) {
                let _ = writeln!(err, "  while: {context}");
            }
            if let Some(d) = e.chain().find_map(|c| c.downcast_ref::<WithDetails>()) {
                let _ = write!(err, "{}", d.details);
            }
            for w in &warnings {
                let _ = writeln!(err, "warning: {w}");
            }
            if e.chain().any(|c| c.downcast_ref::<Usage>().is_some()) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

/// A usage error found after parsing (conflicting outputs, an unknown picture format): exit 2,
/// like clap's own.
#[derive(Debug)]
pub struct Usage(pub String);

impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Usage {}

/// An error whose one-line reason goes first and whose long details (a check report) follow
/// the context lines.
#[derive(Debug)]
pub struct WithDetails {
    pub reason: String,
    pub details: String,
}

impl std::fmt::Display for WithDetails {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)
    }
}

impl std::error::Error for WithDetails {}

fn run(cli: Cli, warnings: &mut Vec<String>) -> Result<()> {
    match &cli.command {
        Some(Command::Profile) => commands::run_profile(),
        Some(Command::Specimen(a)) => commands::run_specimen(a),
        Some(Command::Skeleton(a)) => commands::run_skeleton(a),
        Some(Command::Check(a)) => commands::run_check(a),
        Some(Command::Preview(a)) => commands::run_preview(a, warnings),
        None => commands::run_slice(&cli.slice, warnings),
    }
}

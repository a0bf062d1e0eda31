//! The command line: what each `quadflight` subcommand does once `main.rs` has parsed
//! it, one file per subcommand, over the same validation, limits and planning as the
//! HTTP API (`service`), so the CLI and the API accept and answer the same documents.
//!
//! Output goes to standard output unless `--out` names a file (`-` is standard output
//! too); progress, warnings and errors go to standard error. Bad input exits 2, any
//! other failure 1, and a reader that closes the pipe early ends the command quietly.

pub mod bench;
pub mod fly;
mod io;
pub mod openapi;
pub mod plan;
pub mod serve;
pub mod study;
pub mod twin;

use crate::flight::SpecError;
use std::process::ExitCode;

/// A CLI failure: bad input exits 2, anything else 1.
pub enum Failure {
    /// Input that is wrong, naming its field.
    Input(SpecError),
    /// Anything else: a file that cannot be read or written, a server that fails.
    Other(String),
    /// Standard output was closed by its reader: nothing more to say.
    ClosedPipe,
}

impl From<SpecError> for Failure {
    fn from(e: SpecError) -> Self {
        Failure::Input(e)
    }
}

/// The exit code of a command's result, the failure said on standard error.
pub fn exit_code(result: Result<(), Failure>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            if e.field.is_empty() {
                eprintln!("error: {}", e.message);
            } else {
                eprintln!("error: {}: {}", e.field, e.message);
            }
            ExitCode::from(2)
        }
        Err(Failure::ClosedPipe) => ExitCode::SUCCESS,
        Err(Failure::Other(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(1)
        }
    }
}

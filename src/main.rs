//! The `sfa-icac` binary: a thin wrapper around [`sfa_icac::cli::run`].

use std::process::ExitCode;

fn main() -> ExitCode {
    match sfa_icac::cli::run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", sfa_icac::cli::error_report(&e));
            ExitCode::FAILURE
        }
    }
}

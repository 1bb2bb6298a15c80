//! `cfbs` binary: clap → [`cfbs::cli::run`].
use std::process::ExitCode;

use clap::Parser;

/// Counts allocations per thread, so `cfbs bench` can show the control step makes none.
#[global_allocator]
static ALLOC: cfbs::bench::CountingAlloc = cfbs::bench::CountingAlloc;

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = cfbs::cli::Cli::parse();
    match cfbs::cli::run(cli, &mut std::io::stdout().lock()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cfbs: error: {e}");
            ExitCode::FAILURE
        }
    }
}

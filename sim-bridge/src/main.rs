//! `sim-bridge` binary: clap → [`sim_bridge::cli::run`].
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = sim_bridge::cli::Cli::parse();
    match sim_bridge::cli::run(cli, &mut std::io::stdout().lock()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim-bridge: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

//! `excavator`: command-line front end of the excavator simulator.

mod bench;
mod plot;
mod simulate;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Hydraulic excavator simulator for straight-line scraping.
#[derive(Parser)]
#[command(name = "excavator", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Open-loop simulation of valve commands read from a CSV file.
    Simulate(simulate::Args),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// Control steps (10 ms each) per second of the plant on one thread.
    Plant {
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Simulated seconds to run (more gives a steadier figure).
        #[arg(long, default_value_t = 200.0)]
        seconds: f64,
        /// Parameter file (JSON or TOML) replacing the defaults.
        #[arg(long)]
        params: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(args) => simulate::run(&args),
        Command::Bench { what: BenchWhat::Plant { json, seconds, params } } => bench::plant(json, seconds, params.as_deref()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

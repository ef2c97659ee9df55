//! The `tanglekit` command: argument parsing over the library.

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "tanglekit",
    version,
    about = "Geometry, topology and dynamics of tangled active filaments"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise a tangle file (worms, points, lengths, provenance)
    Info(cli::info::Args),
    /// Random tangle of persistent-walk worms packed in a box without overlap
    Generate(cli::generate::Args),
    /// Convert a tangle between formats (.json, .csv, .mat, .vtk)
    Convert(cli::convert::Args),
    /// Simulate active elastic worms (rods with a driven head) starting from a tangle
    Simulate(cli::simulate::Args),
}

fn main() {
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        Command::Info(a) => cli::info::run(&a),
        Command::Generate(a) => cli::generate::run(&a),
        Command::Convert(a) => cli::convert::run(&a),
        Command::Simulate(a) => cli::simulate::run(&a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

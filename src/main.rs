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
    /// Centrelines from a segmented label volume (NIfTI) by diffusion maps
    Reconstruct(cli::reconstruct::Args),
    /// Label volume (NIfTI) of tubes around a tangle's centrelines
    Voxelize(cli::voxelize::Args),
}

fn main() {
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        Command::Info(a) => cli::info::run(&a),
        Command::Reconstruct(a) => cli::reconstruct::run(&a),
        Command::Voxelize(a) => cli::voxelize::run(&a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

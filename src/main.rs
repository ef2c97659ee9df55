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
    /// Gait parameters (alpha, lambda, v, gamma, R) from worm-head tracks
    FitGait(cli::fit_gait::Args),
    /// Synthetic worm-head tracks from the 2D head model, as TrackMate CSV
    SynthTracks(cli::synth_tracks::Args),
}

fn main() {
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        Command::Info(a) => cli::info::run(&a),
        Command::FitGait(a) => cli::fit_gait::run(&a),
        Command::SynthTracks(a) => cli::synth_tracks::run(&a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

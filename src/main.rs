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
    /// Mean-field tangling index T at one gait (gamma, R), as JSON
    TanglingIndex(cli::tangling_index::Args),
    /// Mean-field tangling phase diagram T(gamma, R): CSV, JSON and heat map
    PhaseDiagram(cli::phase_diagram::Args),
}

fn main() {
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        Command::Info(a) => cli::info::run(&a),
        Command::TanglingIndex(a) => cli::tangling_index::run(&a),
        Command::PhaseDiagram(a) => cli::phase_diagram::run(&a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

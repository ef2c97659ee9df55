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
    /// Strain, chirality, linking, contact link, tangle graph, T_c(r) and spacing of a tangle
    Analyze(cli::analyze::Args),
    /// Gait parameters (alpha, lambda, v, gamma, R) from worm-head tracks
    FitGait(cli::fit_gait::Args),
    /// Synthetic worm-head tracks from the 2D head model, as TrackMate CSV
    SynthTracks(cli::synth_tracks::Args),
    /// Mean-field tangling index T at one gait (gamma, R), as JSON
    TanglingIndex(cli::tangling_index::Args),
    /// Mean-field tangling phase diagram T(gamma, R): CSV, JSON and heat map
    PhaseDiagram(cli::phase_diagram::Args),
    /// Centrelines from a segmented label volume (NIfTI) by diffusion maps
    Reconstruct(cli::reconstruct::Args),
    /// Label volume (NIfTI) of tubes around a tangle's centrelines
    Voxelize(cli::voxelize::Args),
    /// Simulate active elastic worms (rods with a driven head) starting from a tangle
    Simulate(cli::simulate::Args),
    /// Many simulations from one plan (parameter sweeps, seeds), sharded or SLURM arrays
    Ensemble(cli::ensemble::Args),
    /// The largest cluster of touching worms of a tangle, as a start for simulate
    ExtractCluster(cli::extract_cluster::Args),
}

fn main() {
    // `tanglekit info t.json | head` closes stdout early; that is the reader's choice,
    // not a crash, so end quietly as Unix tools do instead of printing a panic.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .unwrap_or("");
        if msg.starts_with("failed printing to stdout") && msg.contains("Broken pipe") {
            std::process::exit(141);
        }
        default_hook(info);
    }));
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        Command::Info(a) => cli::info::run(&a),
        Command::Generate(a) => cli::generate::run(&a),
        Command::Convert(a) => cli::convert::run(&a),
        Command::Analyze(a) => cli::analyze::run(&a),
        Command::FitGait(a) => cli::fit_gait::run(&a),
        Command::SynthTracks(a) => cli::synth_tracks::run(&a),
        Command::TanglingIndex(a) => cli::tangling_index::run(&a),
        Command::PhaseDiagram(a) => cli::phase_diagram::run(&a),
        Command::Reconstruct(a) => cli::reconstruct::run(&a),
        Command::Voxelize(a) => cli::voxelize::run(&a),
        Command::Simulate(a) => cli::simulate::run(&a),
        Command::Ensemble(a) => cli::ensemble::run(&a),
        Command::ExtractCluster(a) => cli::extract_cluster::run(&a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

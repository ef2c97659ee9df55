//! `tanglekit info FILE`: what a tangle file holds, as a quick check after conversion.

use super::TangleInput;

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    #[command(flatten)]
    pub input: TangleInput,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let t = args.input.load()?;
    let lengths: Vec<f64> = t.worms().iter().map(|w| w.length()).collect();
    let mean = lengths.iter().sum::<f64>() / lengths.len() as f64;
    let summary = serde_json::json!({
        "file": args.input.file.display().to_string(),
        "n_worms": t.n_worms(),
        "n_points": t.n_points(),
        "units": t.units(),
        "worm_radius": t.worm_radius(),
        "mean_length": mean,
        "min_length": lengths.iter().cloned().fold(f64::INFINITY, f64::min),
        "max_length": lengths.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        "provenance": t.provenance,
    });
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

//! `tanglekit synth-tracks`: TrackMate-format tracks drawn from the 2D head model.

use std::path::PathBuf;
use tanglekit::gait::synth::{self, SynthParams};

#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Turning rate alpha (rad/s)
    #[arg(long)]
    pub alpha: f64,
    /// Switching rate lambda (1/s)
    #[arg(long)]
    pub lambda: f64,
    /// Speed v (mm/s)
    #[arg(long)]
    pub speed: f64,
    /// Rotational diffusivity D_R (rad^2/s)
    #[arg(long, default_value_t = 0.0)]
    pub rot_noise: f64,
    /// Localisation noise: standard deviation per coordinate of each recorded position (mm)
    #[arg(long, default_value_t = 0.0)]
    pub pos_noise: f64,
    /// Translational diffusivity D_T (mm^2/s)
    #[arg(long, default_value_t = 0.0)]
    pub trans_noise: f64,
    /// Frames per second
    #[arg(long)]
    pub fps: f64,
    /// Duration of each track (s)
    #[arg(long)]
    pub duration: f64,
    /// Number of tracks
    #[arg(long, default_value_t = 1)]
    pub count: usize,
    /// Random seed (track k uses stream k)
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output file (mm and s)
    #[arg(long)]
    pub out: PathBuf,
    /// Output layout: csv (TrackMate 7 spots table) or trackmate-xml (TrackMate session, as File > Save writes)
    #[arg(long, default_value = "csv")]
    pub format: String,
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    let p = SynthParams {
        alpha: a.alpha,
        lambda: a.lambda,
        speed: a.speed,
        rot_noise: a.rot_noise,
        trans_noise: a.trans_noise,
        pos_noise: a.pos_noise,
        fps: a.fps,
        duration: a.duration,
    };
    p.validate()?;
    anyhow::ensure!(a.count >= 1, "--count must be at least 1");
    let xml = match a.format.as_str() {
        "csv" => false,
        "trackmate-xml" => true,
        other => anyhow::bail!("--format '{other}': use csv or trackmate-xml"),
    };
    let tracks = synth::simulate_tracks(&p, a.count, a.seed);
    tanglekit::io::write_atomic(&a.out, |w| {
        if xml {
            synth::write_trackmate_session_xml(w, &tracks, a.fps)
        } else {
            synth::write_trackmate_csv(w, &tracks, a.fps)
        }
    })?;
    let switches: usize = tracks.iter().map(|t| t.n_switches).sum();
    let gamma = tanglekit::numbers::chirality_number(a.alpha, a.lambda);
    eprintln!(
        "wrote {} tracks x {} frames to {} (gamma = {gamma:.3}, {switches} switches drawn)",
        a.count,
        tracks[0].x.len(),
        a.out.display()
    );
    Ok(())
}

//! Where `--likelihood-model auto` should switch from the chord HMM to the state-space
//! likelihood: both models on the same tracks at the noise floor's settings of
//! `gait_noise_floor` (30 frames/s, v = 1 mm/s, alpha = 2 rad/s, D_R / alpha = 0.1, the
//! SI's two gaits) at localisation noise around the threshold
//! (`gait::kalman::AUTO_NOISE_STEP_FRACTION`, 5 % of a frame's step). Median relative
//! error over COUNT tracks, the number of 95 % intervals covering the truth, and how
//! many of the tracks `auto` gives to the state-space likelihood.
//!
//! cargo run --release --example gait_auto_threshold -- [COUNT=12] [SEED=1] [DURATION=120] [FRACS=0.03,0.05,0.07,0.10] [DR=0.1]
//!
//! FRACS is a comma-separated list of sigma / (v dt), DR is D_R / alpha (0 checks
//! the state-space fit without rotational noise). With a longer DURATION or more
//! tracks the same example measures whether the state-space fit's low sigma is a
//! finite-sample bias. Each row is printed as soon as it is done (a state-space fit
//! whose intervals fall back to the profile likelihood can be slow); fits without
//! information intervals are listed on stderr.
use rayon::prelude::*;
use std::io::Write;
use tanglekit::gait::{self, kalman, likelihood, synth::*, tracks::Segment};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(12);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let duration: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(120.0);
    let fracs: Vec<f64> = args.get(4).map_or(vec![0.03, 0.05, 0.07, 0.10], |s| {
        s.split(',')
            .map(|x| {
                x.trim()
                    .parse()
                    .expect("FRACS: numbers separated by commas")
            })
            .collect()
    });
    let t0 = std::time::Instant::now();
    let dr: f64 = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(0.1);
    let (fps, alpha, speed) = (30.0, 2.0, 1.0);
    let dt = 1.0 / fps;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{count} tracks of {duration} s at {fps} frames/s, v = {speed} mm/s, alpha = {alpha} rad/s, D_R/alpha = {dr}, seed {seed}\n");
    let _ = writeln!(out, "| gamma | sigma / (v dt) | model | alpha | gamma | v | sigma | alpha CI covers | lambda CI covers | gamma CI covers | v CI covers | no fit | no CI | auto picks state-space |");
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let _ = out.flush();
    for gamma in [0.68, 0.36] {
        for &frac in &fracs {
            let lambda = tanglekit::numbers::switching_rate(alpha, gamma);
            let sigma = frac * speed / fps;
            let p = SynthParams {
                alpha,
                lambda,
                speed,
                rot_noise: dr * alpha,
                trans_noise: 0.0,
                pos_noise: sigma,
                fps,
                duration,
            };
            let trs = simulate_tracks(&p, count, seed);
            let segs: Vec<[Segment; 1]> = trs
                .iter()
                .map(|tr| {
                    [Segment {
                        start_frame: 0,
                        x: tr.x.clone(),
                        y: tr.y.clone(),
                    }]
                })
                .collect();
            // Which model `auto` would take for each track, from the chord fit's speed.
            let chord_opts = likelihood::LikelihoodOptions {
                model: likelihood::LikelihoodModel::Chords,
                ..Default::default()
            };
            let auto_ss = segs
                .par_iter()
                .filter(|seg| {
                    likelihood::fit_likelihood(&seg[..], dt, &chord_opts)
                        .is_some_and(|c| kalman::auto_prefers_state_space(&seg[..], dt, &c))
                })
                .count();
            for model in [
                likelihood::LikelihoodModel::Chords,
                likelihood::LikelihoodModel::StateSpace,
            ] {
                let opts = likelihood::LikelihoodOptions {
                    model,
                    ..Default::default()
                };
                // Fitted in parallel; each fit is deterministic, so the table is too.
                let fits: Vec<_> = segs
                    .par_iter()
                    .map(|seg| likelihood::fit_likelihood(&seg[..], dt, &opts))
                    .collect();
                let mut r: [Vec<f64>; 4] = Default::default();
                let mut cover = [0usize; 4];
                let (mut failed, mut no_ci) = (0usize, 0usize);
                let inside =
                    |ci: Option<(f64, f64)>, t: f64| ci.is_some_and(|(a, b)| a <= t && t <= b);
                for (k, f) in fits.into_iter().enumerate() {
                    let Some(f) = f else {
                        failed += 1;
                        continue;
                    };
                    r[0].push(f.alpha / alpha - 1.0);
                    r[1].push(f.gamma / gamma - 1.0);
                    r[2].push(f.speed / speed - 1.0);
                    if sigma > 0.0 {
                        r[3].push(f.pos_noise / sigma - 1.0);
                    }
                    cover[0] += inside(f.alpha_ci, alpha) as usize;
                    cover[1] += inside(f.lambda_ci, lambda) as usize;
                    cover[2] += inside(f.gamma_ci, gamma) as usize;
                    cover[3] += inside(f.speed_ci, speed) as usize;
                    no_ci += (f.alpha_ci.is_none() || f.lambda_ci.is_none() || f.gamma_ci.is_none())
                        as usize;
                    if f.intervals.method != kalman::IntervalMethod::Information {
                        eprintln!(
                            "{} gamma {gamma} sigma {frac:.2} track {k}: {} ({})",
                            model.name(),
                            f.intervals.method.name(),
                            f.intervals.note.as_deref().unwrap_or("")
                        );
                    }
                }
                // v's bias is a few 1e-4 (BENCHMARKS.md), below the table's rounding.
                if !r[2].is_empty() {
                    let n = r[2].len() as f64;
                    let mean = r[2].iter().sum::<f64>() / n;
                    let var =
                        r[2].iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
                    eprintln!(
                        "{} gamma {gamma} sigma {frac:.2}: v error mean {mean:+.2e} (se {:.1e}), sd {:.1e}",
                        model.name(),
                        (var / n).sqrt(),
                        var.sqrt()
                    );
                }
                let m = |v: &Vec<f64>| {
                    gait::median(v).map_or("-".to_string(), |x| format!("{:+.1} %", x * 100.0))
                };
                let c = |k: usize| format!("{} / {count}", cover[k]);
                let _ = writeln!(
                    out,
                    "| {gamma} | {frac:.2} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {failed} | {no_ci} | {auto_ss} / {count} |",
                    model.name(),
                    m(&r[0]),
                    m(&r[1]),
                    m(&r[2]),
                    m(&r[3]),
                    c(0),
                    c(1),
                    c(2),
                    c(3)
                );
                let _ = out.flush();
            }
        }
    }
    eprintln!("{:.1} s wall", t0.elapsed().as_secs_f64());
}

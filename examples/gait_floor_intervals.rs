//! Why the state-space fit's intervals at the D_R floor cover or miss the truth: per
//! track, tracks without rotational noise (30 frames/s, v = 1 mm/s, alpha = 2 rad/s,
//! the SI's two gaits, `--likelihood-model state-space`, which refits with the sign
//! hypotheses pruned where D_R comes out at its floor). For alpha, lambda and gamma it
//! prints each track's error on the log scale, the se its 95 % interval implies
//! (log-width / 3.92) and their ratio z; per row, coverage, the mean of z (bias in se
//! units) and the sd of the log errors against the rms se (width): intervals that are
//! right have mean z near 0 and sd(error) / rms(se) near 1.
//!
//! cargo run --release --example gait_floor_intervals -- [COUNT=12] [SEEDS=1] [DURATION=120] [FRACS=0.333] [DR=0]
//!
//! SEEDS is a comma-separated list (each seed draws COUNT tracks per gait, pooled in
//! the row), FRACS sigma / (v dt), DR D_R / alpha.
use rayon::prelude::*;
use std::io::Write;
use tanglekit::gait::{likelihood, synth::*, tracks::Segment};

fn list(s: Option<&String>, default: &str) -> Vec<f64> {
    s.map_or(default, |s| s.as_str())
        .split(',')
        .map(|x| x.trim().parse().expect("a comma-separated list of numbers"))
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(12);
    let seeds: Vec<u64> = list(args.get(2), "1").iter().map(|&s| s as u64).collect();
    let duration: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(120.0);
    let fracs = list(args.get(4), "0.333");
    let dr: f64 = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    let (fps, alpha, speed) = (30.0, 2.0, 1.0);
    let dt = 1.0 / fps;
    let opts = likelihood::LikelihoodOptions {
        model: likelihood::LikelihoodModel::StateSpace,
        ..Default::default()
    };
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{count} tracks a seed of {duration} s, seeds {seeds:?}, D_R/alpha = {dr}, model state-space\n");
    let mut summary = Vec::new();
    for gamma in [0.68, 0.36] {
        let lambda = tanglekit::numbers::switching_rate(alpha, gamma);
        for &frac in &fracs {
            let p = SynthParams {
                alpha,
                lambda,
                speed,
                rot_noise: dr * alpha,
                trans_noise: 0.0,
                pos_noise: frac * speed / fps,
                fps,
                duration,
            };
            let segs: Vec<(u64, usize, [Segment; 1])> = seeds
                .iter()
                .flat_map(|&seed| {
                    simulate_tracks(&p, count, seed)
                        .into_iter()
                        .enumerate()
                        .map(move |(k, tr)| {
                            (
                                seed,
                                k,
                                [Segment {
                                    start_frame: 0,
                                    x: tr.x,
                                    y: tr.y,
                                }],
                            )
                        })
                })
                .collect();
            // Each fit is deterministic, so the table does not depend on the threads.
            let fits: Vec<_> = segs
                .par_iter()
                .map(|(_, _, s)| likelihood::fit_likelihood(&s[..], dt, &opts))
                .collect();
            let _ = writeln!(out, "gamma {gamma}, sigma {frac} step: seed track | ln err / se / z for alpha, lambda, gamma | D_R | method");
            // Per target: (log error, se) of every fit with an interval, and coverage.
            let mut e: [Vec<(f64, f64)>; 3] = Default::default();
            let mut cover = [0usize; 3];
            let mut n = 0usize;
            for ((seed, k, _), f) in segs.iter().zip(fits) {
                let Some(f) = f else {
                    let _ = writeln!(out, "  {seed} {k:2} | no fit");
                    continue;
                };
                n += 1;
                let mut line = format!("  {seed} {k:2} |");
                for (j, (est, ci, truth)) in [
                    (f.alpha, f.alpha_ci, alpha),
                    (f.lambda, f.lambda_ci, lambda),
                    (f.gamma, f.gamma_ci, gamma),
                ]
                .into_iter()
                .enumerate()
                {
                    let err = (est / truth).ln();
                    match ci {
                        Some((a, b)) => {
                            let se = (b / a).ln() / (2.0 * 1.959964);
                            cover[j] += (a <= truth && truth <= b) as usize;
                            e[j].push((err, se));
                            line += &format!(" {err:+.4} {se:.4} {:+.2} |", err / se);
                        }
                        None => line += &format!(" {err:+.4} - - |"),
                    }
                }
                line += &format!(
                    " {} | {}",
                    f.rot_noise.map_or("floor".into(), |r| format!("{r:.2e}")),
                    f.intervals.method.name()
                );
                let _ = writeln!(out, "{line}");
            }
            let stats = |v: &Vec<(f64, f64)>| {
                let m = v.len().max(1) as f64;
                let mz = v.iter().map(|(e, s)| e / s).sum::<f64>() / m;
                let me = v.iter().map(|(e, _)| e).sum::<f64>() / m;
                let sd = (v.iter().map(|(e, _)| (e - me).powi(2)).sum::<f64>()
                    / (m - 1.0).max(1.0))
                .sqrt();
                let rms = (v.iter().map(|(_, s)| s * s).sum::<f64>() / m).sqrt();
                (mz, me, sd, rms)
            };
            let mut row = format!("| {gamma} | {frac} | {n} |");
            for j in 0..3 {
                if e[j].is_empty() {
                    row += &format!(" 0/{n} | - | - | - |");
                    continue;
                }
                let (mz, me, sd, rms) = stats(&e[j]);
                row += &format!(
                    " {}/{} | {mz:+.2} | {me:+.3} | {sd:.3} / {rms:.3} = {:.2} |",
                    cover[j],
                    n,
                    sd / rms
                );
            }
            let _ = writeln!(out, "{row}\n");
            let _ = out.flush();
            summary.push(row);
        }
    }
    let _ = writeln!(out, "| gamma | sigma / (v dt) | fits | alpha covers | mean z | mean ln err | sd(ln err) / rms se | lambda covers | mean z | mean ln err | sd / rms se | gamma covers | mean z | mean ln err | sd / rms se |");
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in summary {
        let _ = writeln!(out, "{r}");
    }
}

//! Bias, scatter and interval coverage of pooled fits over many draws (issue 10 item
//! 5): for each regime of the `gait_pooled` table, SEEDS draws of COUNT tracks of 100
//! rad each, each pooled by `likelihood::fit_pooled`; per parameter the mean and
//! standard deviation over draws of ln(estimate / truth), the mean half-width of the
//! 95 % interval on the same log scale, and how many intervals cover the truth. With
//! `floor` only the four rows of the floor (untangling, gamma 0.36, D_R /
//! alpha >= 0.2).
//!
//! cargo run --release --example gait_pooled_coverage -- [COUNT=20] [SEEDS=20] [floor]
use std::f64::consts::TAU;
use tanglekit::gait::{likelihood, synth::*, tracks};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let seeds: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let only_floor = args.get(3).is_some_and(|s| s == "floor");
    let names = ["alpha", "lambda", "gamma", "v"];
    println!("{count} tracks of 100 rad each, seeds 1-{seeds}; per parameter: mean and sd over draws of ln(estimate / truth), mean 95 % half-width on that scale, intervals covering the truth\n");
    print!("| regime | gamma | D_R/alpha | pos. noise |");
    for n in names {
        print!(" {n} bias | {n} sd | {n} half-width | {n} covered |");
    }
    println!(" D_R bias | sigma bias |");
    println!("|{}", "---|".repeat(4 + 4 * 4 + 2));
    let mut total = [0usize; 4];
    let mut fits = 0usize;
    for (name, fps, alpha, speed) in [
        ("untangling 1067 fps", 1067.0, 30.0, 100.0),
        ("tangling 30 fps", 30.0, 0.8, 3.0),
    ] {
        for gamma in [0.68, 0.36] {
            for dr in [0.1, 0.2, 0.4] {
                for pn in [0.0, 0.03] {
                    if only_floor && !(fps > 100.0 && gamma == 0.36 && dr >= 0.2) {
                        continue;
                    }
                    let lambda = alpha / (TAU * gamma);
                    let p = SynthParams {
                        alpha,
                        lambda,
                        speed,
                        rot_noise: dr * alpha,
                        trans_noise: 0.0,
                        pos_noise: pn * speed / fps,
                        fps,
                        duration: 100.0 / alpha,
                    };
                    let truth = [alpha, lambda, gamma, speed];
                    let mut err: Vec<[f64; 4]> = Vec::new();
                    let (mut hw, mut cov) = ([0.0f64; 4], [0usize; 4]);
                    let (mut dr_err, mut sigma_err) = (0.0, 0.0);
                    for seed in 1..=seeds {
                        let per: Vec<Vec<tracks::Segment>> = simulate_tracks(&p, count, seed)
                            .into_iter()
                            .map(|t| {
                                vec![tracks::Segment {
                                    start_frame: 0,
                                    x: t.x,
                                    y: t.y,
                                }]
                            })
                            .collect();
                        let refs: Vec<&[tracks::Segment]> =
                            per.iter().map(|v| v.as_slice()).collect();
                        let Ok(l) = likelihood::fit_pooled(&refs, 1.0 / fps, &Default::default())
                        else {
                            continue;
                        };
                        let est = [l.alpha, l.lambda, l.gamma, l.speed];
                        let cis = [l.alpha_ci, l.lambda_ci, l.gamma_ci, l.speed_ci];
                        let mut row = [0.0; 4];
                        for k in 0..4 {
                            row[k] = (est[k] / truth[k]).ln();
                            if let Some((a, b)) = cis[k] {
                                hw[k] += (b / a).ln() / 2.0;
                                cov[k] += usize::from(a <= truth[k] && truth[k] <= b);
                            }
                        }
                        err.push(row);
                        dr_err += l.rot_noise.unwrap_or(0.0) / (dr * alpha) - 1.0;
                        sigma_err += if pn > 0.0 {
                            l.pos_noise / (pn * speed / fps) - 1.0
                        } else {
                            l.pos_noise / (speed / fps)
                        };
                    }
                    let n = err.len() as f64;
                    print!("| {name} | {gamma} | {dr} | {pn} |");
                    for k in 0..4 {
                        let m = err.iter().map(|r| r[k]).sum::<f64>() / n;
                        let sd = (err.iter().map(|r| (r[k] - m).powi(2)).sum::<f64>() / (n - 1.0))
                            .sqrt();
                        let fmt = |x: f64| {
                            if k == 3 {
                                format!("{:+.1e}", x)
                            } else {
                                format!("{:+.3}", x)
                            }
                        };
                        print!(
                            " {} | {} | {} | {}/{} |",
                            fmt(m),
                            fmt(sd).trim_start_matches('+'),
                            fmt(hw[k] / n).trim_start_matches('+'),
                            cov[k],
                            err.len()
                        );
                        total[k] += cov[k];
                    }
                    // sigma: relative error, or sigma / step when there is none.
                    println!(" {:+.3} | {:+.3} |", dr_err / n, sigma_err / n);
                    fits += err.len();
                }
            }
        }
    }
    println!();
    for k in 0..4 {
        println!(
            "{} intervals cover the truth in {} of {fits} pooled fits ({:.1} %)",
            names[k],
            total[k],
            100.0 * total[k] as f64 / fits as f64
        );
    }
}

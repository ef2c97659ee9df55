//! How much the pooled fit leaves on the table (issue 10 item 5): over SEEDS draws of
//! COUNT tracks of 100 rad in the floor's four rows (untangling, gamma 0.36, D_R /
//! alpha 0.2 and 0.4, with and without 3 % localisation noise), the mean and standard
//! deviation over draws of ln(estimate / truth) for alpha, lambda and gamma from
//!
//! * `auto`: `likelihood::fit_pooled` as it is (the automatic spacing);
//! * `block M`: the same with the heading spacing fixed at M frames;
//! * `state-space`: `fit_pooled` with the state-space likelihood (when STATE_SPACE=1);
//! * `heading HMM @1`, `@8`: the switching HMM on the simulated, error-free heading at
//!   every frame (the exact likelihood of the heading at frames) and at every 8th;
//! * `oracle`: the true switches (lambda = switches / time) and alpha from the true
//!   heading regressed on the true turning sign;
//!
//! the share of draws whose gamma is within 10 %, and the Cramer-Rao bound on
//! sd(ln gamma), sd(ln lambda), sd(ln alpha): the inverse of the mean over draws of the
//! heading HMM's observed information at the truth, per frame and at every 8th frame.
//!
//! cargo run --release --example gait_pooled_information -- [COUNT=20] [SEEDS=20]
use rayon::prelude::*;
use std::f64::consts::TAU;
use tanglekit::gait::likelihood::{self, LikelihoodModel, LikelihoodOptions};
use tanglekit::gait::{synth::*, tracks};

const BLOCKS: [usize; 4] = [1, 2, 4, 16];

fn inverse3(a: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let m = nalgebra::Matrix3::from_fn(|i, j| a[i][j]);
    let c = m.try_inverse().expect("information matrix singular");
    std::array::from_fn(|i| std::array::from_fn(|j| c[(i, j)]))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let seeds: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let state_space = std::env::var("STATE_SPACE").is_ok_and(|v| v == "1");
    let (alpha, gamma, fps, speed) = (30.0, 0.36, 1067.0, 100.0);
    let lambda = alpha / (TAU * gamma);
    let dt = 1.0 / fps;
    let mut methods: Vec<String> = vec!["auto".into()];
    methods.extend(BLOCKS.iter().map(|b| format!("block {b}")));
    if state_space {
        methods.push("state-space".into());
    }
    methods.extend([
        "heading HMM @1".into(),
        "heading HMM @8".into(),
        "oracle".into(),
    ]);
    println!("{count} tracks of 100 rad each, seeds 1-{seeds}; mean and sd over draws of ln(estimate / truth); 'within 10 %': draws with |gamma / truth - 1| < 0.1\n");
    println!("| D_R/alpha | pos. noise | method | spacing (frames) | alpha bias | alpha sd | lambda bias | lambda sd | gamma bias | gamma sd | gamma within 10 % |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let mut bounds = Vec::new();
    for (dr, pn) in [(0.2, 0.0), (0.2, 0.03), (0.4, 0.0), (0.4, 0.03)] {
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
        let truth = [alpha, lambda, gamma];
        // Per draw: per method (ln-errors or None, spacing), and the two informations.
        type Draw = (Vec<Option<([f64; 3], usize)>>, [[f64; 3]; 3], [[f64; 3]; 3]);
        let draws: Vec<Draw> = (1..=seeds)
            .into_par_iter()
            .map(|seed| {
                let sim = simulate_tracks(&p, count, seed);
                let per: Vec<Vec<tracks::Segment>> = sim
                    .iter()
                    .map(|t| {
                        vec![tracks::Segment {
                            start_frame: 0,
                            x: t.x.clone(),
                            y: t.y.clone(),
                        }]
                    })
                    .collect();
                let refs: Vec<&[tracks::Segment]> = per.iter().map(|v| v.as_slice()).collect();
                let err =
                    |e: [f64; 3]| -> [f64; 3] { std::array::from_fn(|k| (e[k] / truth[k]).ln()) };
                let pooled = |opts: LikelihoodOptions| {
                    likelihood::fit_pooled(&refs, dt, &opts)
                        .ok()
                        .map(|l| (err([l.alpha, l.lambda, l.gamma]), l.spacing))
                };
                let mut row = vec![pooled(Default::default())];
                for b in BLOCKS {
                    row.push(pooled(LikelihoodOptions {
                        block: Some(b),
                        ..Default::default()
                    }));
                }
                if state_space {
                    row.push(pooled(LikelihoodOptions {
                        model: LikelihoodModel::StateSpace,
                        ..Default::default()
                    }));
                }
                let mut info = [[[0.0; 3]; 3]; 2];
                for (slot, m) in [1usize, 8].into_iter().enumerate() {
                    let chains: Vec<Vec<f64>> = sim
                        .iter()
                        .map(|t| {
                            t.theta
                                .iter()
                                .step_by(m)
                                .collect::<Vec<_>>()
                                .windows(2)
                                .map(|w| w[1] - w[0])
                                .collect()
                        })
                        .collect();
                    let delta = m as f64 * dt;
                    let var = 2.0 * p.rot_noise * delta;
                    info[slot] = likelihood::heading_increment_information(
                        &chains, delta, alpha, lambda, var,
                    );
                    let fit =
                        likelihood::fit_heading_increments(&chains, delta, &Default::default());
                    row.push(fit.map(|f| {
                        let g = tanglekit::numbers::chirality_number(f.alpha, f.lambda);
                        (err([f.alpha, f.lambda, g]), m)
                    }));
                }
                // Oracle: every switch seen; alpha by least squares of the heading's
                // increments on the mean turning sign over each frame.
                let switches: usize = sim.iter().map(|t| t.n_switches).sum();
                let time: f64 = sim.iter().map(|t| (t.theta.len() - 1) as f64 * dt).sum();
                let (mut sx, mut ss) = (0.0, 0.0);
                for t in &sim {
                    for i in 0..t.theta.len() - 1 {
                        let s = 0.5 * (t.sign[i] as f64 + t.sign[i + 1] as f64);
                        sx += s * (t.theta[i + 1] - t.theta[i]);
                        ss += s * s * dt;
                    }
                }
                let (a, l) = (sx / ss, switches as f64 / time);
                row.push(Some((err([a, l, a / (TAU * l)]), 1)));
                (row, info[0], info[1])
            })
            .collect();
        for (mi, name) in methods.iter().enumerate() {
            let ok: Vec<([f64; 3], usize)> = draws.iter().filter_map(|d| d.0[mi]).collect();
            let n = ok.len() as f64;
            let mut spacings: Vec<usize> = ok.iter().map(|r| r.1).collect();
            spacings.sort();
            spacings.dedup();
            let sp = spacings
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ");
            print!("| {dr} | {pn} | {name} | {sp} |");
            for k in 0..3 {
                let m = ok.iter().map(|r| r.0[k]).sum::<f64>() / n;
                let sd = (ok.iter().map(|r| (r.0[k] - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
                print!(" {m:+.3} | {sd:.3} |");
            }
            let within = ok
                .iter()
                .filter(|r| (r.0[2].exp() - 1.0).abs() < 0.1)
                .count();
            println!(" {within}/{} |", ok.len());
        }
        let mut b = Vec::new();
        for slot in [1usize, 2] {
            let mut mean = [[0.0; 3]; 3];
            for d in &draws {
                let info = if slot == 1 { d.1 } else { d.2 };
                for i in 0..3 {
                    for j in 0..3 {
                        mean[i][j] += info[i][j] / draws.len() as f64;
                    }
                }
            }
            let c = inverse3(mean);
            let var_g = c[0][0] + c[1][1] - 2.0 * c[0][1];
            b.push([c[0][0].sqrt(), c[1][1].sqrt(), var_g.sqrt()]);
        }
        bounds.push((dr, pn, b));
    }
    println!("\nCramer-Rao bound (inverse mean observed information of the error-free heading at the truth), sd of ln(estimate / truth):\n");
    println!("| D_R/alpha | pos. noise | heading at | alpha | lambda | gamma |");
    println!("|---|---|---|---|---|---|");
    for (dr, pn, b) in bounds {
        for (m, s) in [1, 8].iter().zip(b) {
            println!(
                "| {dr} | {pn} | every {m} frames | {:.3} | {:.3} | {:.3} |",
                s[0], s[1], s[2]
            );
        }
    }
    println!(
        "\nsd(ln gamma) for 90 % of unbiased draws within 10 %: ln(1.1) / 1.645 = {:.3}",
        1.1f64.ln() / 1.645
    );
}

//! How far the paper recipe's low-pass moves gamma: the authors' Kaiser FIR (MATLAB
//! `lowpass`) against the squared Butterworth, on the same synthetic tracks as
//! `gait_recovery` (same seed), in the paper's two regimes and the SI's two gaits.
//! Entries: median over COUNT tracks of (gamma / truth - 1) per filter, and the median
//! per-track ratio gamma_fir / gamma_butterworth - 1.
//!
//! cargo run --release --example gait_filters -- [COUNT=20] [LOOPS=400]
use std::io::Write;
use tanglekit::gait::{self, filter::Filter, synth::*, tracks::Segment};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let loops: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(400.0);
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "{count} tracks of {loops} rad each; median over tracks\n"
    );
    let _ = writeln!(out, "| regime | gamma | D_R/alpha | pos. noise | FIR gamma | Butterworth gamma | FIR / Butterworth per track | FIR lambda | Butterworth lambda |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
    for (name, fps, alpha, cutoff, speed) in [
        ("untangling 1067 fps, 15 ms", 1067.0, 30.0, 0.015, 100.0),
        ("tangling 30 fps, 1.5 s", 30.0, 0.8, 1.5, 3.0),
    ] {
        for gamma in [0.68, 0.36] {
            for dr in [0.0, 0.1, 0.2, 0.4] {
                for pn in [0.0, 0.03] {
                    let lambda = tanglekit::numbers::switching_rate(alpha, gamma);
                    let p = SynthParams {
                        alpha,
                        lambda,
                        speed,
                        rot_noise: dr * alpha,
                        trans_noise: 0.0,
                        pos_noise: pn * speed / fps,
                        fps,
                        duration: loops / alpha,
                    };
                    let trs = simulate_tracks(&p, count, 1);
                    let dt = 1.0 / fps;
                    let mut r: [Vec<f64>; 5] = Default::default();
                    for tr in &trs {
                        let seg = [Segment {
                            start_frame: 0,
                            x: tr.x.clone(),
                            y: tr.y.clone(),
                        }];
                        let f = gait::paper::fit_paper(&seg, dt, cutoff, Filter::Fir).unwrap();
                        let b =
                            gait::paper::fit_paper(&seg, dt, cutoff, Filter::Butterworth).unwrap();
                        let gf = tanglekit::numbers::chirality_number(f.alpha, f.lambda);
                        let gb = tanglekit::numbers::chirality_number(b.alpha, b.lambda);
                        r[0].push(gf / gamma - 1.0);
                        r[1].push(gb / gamma - 1.0);
                        r[2].push(gf / gb - 1.0);
                        r[3].push(f.lambda / lambda - 1.0);
                        r[4].push(b.lambda / lambda - 1.0);
                    }
                    let m = |v: &Vec<f64>| format!("{:+.1} %", gait::median(v).unwrap() * 100.0);
                    let _ = writeln!(
                        out,
                        "| {name} | {gamma} | {dr} | {pn} | {} | {} | {} | {} | {} |",
                        m(&r[0]),
                        m(&r[1]),
                        m(&r[2]),
                        m(&r[3]),
                        m(&r[4])
                    );
                }
            }
        }
    }
}

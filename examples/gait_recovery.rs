//! Recovery of alpha, lambda, v and gamma by both estimators on synthetic tracks.
use tanglekit::gait::{self, synth::*, tracks::Segment};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let loops: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100.0);
    let block: Option<usize> = args.get(3).and_then(|s| s.parse().ok());
    for (name, fps, alpha, cutoff) in [("untangling", 1067.0, 30.0, 0.015), ("tangling", 30.0, 0.8, 1.5)] {
        for gamma in [0.68, 0.36] {
            for dr in [0.0, 0.1, 0.4] {
                for pn in [0.0, 0.03] {
                    let lambda = alpha / (std::f64::consts::TAU * gamma);
                    let speed = if fps > 100.0 { 100.0 } else { 3.0 };
                    let p = SynthParams { alpha, lambda, speed, rot_noise: dr * alpha, trans_noise: 0.0,
                        pos_noise: pn * speed / fps, fps, duration: loops / alpha };
                    let trs = simulate_tracks(&p, count, 1);
                    let dt = 1.0 / fps;
                    let mut ra = vec![]; let mut rl = vec![]; let mut rv = vec![]; let mut rg = vec![];
                    let mut pa = vec![]; let mut pg = vec![];
                    let mut blocks = vec![];
                    for tr in &trs {
                        let seg = Segment { start_frame: 0, x: tr.x.clone(), y: tr.y.clone() };
                        let o = gait::likelihood::LikelihoodOptions { block, ..Default::default() };
                        let f = gait::likelihood::fit_likelihood(std::slice::from_ref(&seg), dt, &o).unwrap();
                        ra.push(f.alpha / alpha - 1.0); rl.push(f.lambda / lambda - 1.0);
                        rv.push(f.speed / speed - 1.0); rg.push(f.gamma / gamma - 1.0);
                        blocks.push(f.spacing as f64 / 100.0);
                        let q = gait::paper::fit_paper(&[seg], dt, cutoff).unwrap();
                        pa.push(q.alpha / alpha - 1.0); pg.push(q.alpha / (std::f64::consts::TAU * q.lambda) / gamma - 1.0);
                    }
                    let m = |v: &Vec<f64>| gait::median(v).unwrap() * 100.0;
                    println!("{name:10} g={gamma} DR/a={dr} pn={pn}: ML a {:+5.1}% l {:+5.1}% v {:+5.1}% g {:+5.1}% (m={}) | paper a {:+6.1}% g {:+6.1}%",
                        m(&ra), m(&rl), m(&rv), m(&rg), m(&blocks), m(&pa), m(&pg));
                }
            }
        }
    }
}

use tanglekit::gait::{self, synth::*, tracks::Segment};
fn main() {
    let args: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let (gamma, dr, pn) = (args[0], args[1], args[2]);
    let alpha = 30.0; let fps = 1067.0; let speed = 100.0;
    let lambda = alpha / (std::f64::consts::TAU * gamma);
    let p = SynthParams { alpha, lambda, speed, rot_noise: dr * alpha, trans_noise: 0.0, pos_noise: pn * speed / fps, fps, duration: 100.0 / alpha };
    for k in 0..5 {
        let tr = simulate_track(&p, 1, k);
        let seg = Segment { start_frame: 0, x: tr.x.clone(), y: tr.y.clone() };
        let f = gait::likelihood::fit_likelihood(&[seg], 1.0/fps, &Default::default()).unwrap();
        println!("true sw {} ({:.1} expected) | a {:.2} l {:.2} g {:.3} ci {:?} sp {} ch {} it {} conv {} rot {:?} sig {:.2e} ll {:.1}",
            tr.n_switches, lambda * p.duration, f.alpha, f.lambda, f.gamma, f.gamma_ci, f.spacing, f.chord, f.iterations, f.converged, f.rot_noise, f.pos_noise, f.log_likelihood);
    }
}

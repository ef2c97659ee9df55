//! Synthetic worm-head tracks from the supplement's 2D head model (eq. SDE2):
//!
//! dX = v N_theta dt + sqrt(2 D_T) dB,   d theta = (-1)^S(t) alpha dt + sqrt(2 D_R) dW,
//!
//! with S a rate-lambda Poisson process started from a fair coin, plus Gaussian
//! localisation (position) noise of standard deviation `pos_noise` on every recorded
//! position, which is what a tracker adds on top of the model.
//!
//! Switching times are drawn exactly (exponential waiting times); between switches the
//! heading drift is integrated exactly, the position by the trapezoidal rule on
//! `SUBSTEPS` sub-steps per frame (heading change per sub-step ~ 0.05 rad in the paper's
//! regimes, position error ~1e-4 of a step). Each track draws from its own random
//! stream (`util::rng_for(seed, track)`), so a track does not depend on how many
//! others are drawn or on the thread count.

use crate::util::rng_for;
use rand::Rng;
use rand_distr::{Distribution, Exp, StandardNormal};
use rayon::prelude::*;

/// Parameters of the head model, in mm and s.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct SynthParams {
    /// Turning rate alpha, rad/s.
    pub alpha: f64,
    /// Switching rate lambda, 1/s.
    pub lambda: f64,
    /// Speed v, mm/s.
    pub speed: f64,
    /// Rotational diffusivity D_R, rad^2/s.
    pub rot_noise: f64,
    /// Translational diffusivity D_T, mm^2/s.
    pub trans_noise: f64,
    /// Localisation noise, standard deviation per coordinate, mm.
    pub pos_noise: f64,
    /// Frames per second.
    pub fps: f64,
    /// Track duration, s.
    pub duration: f64,
}

/// Sub-steps per frame for the position quadrature.
pub const SUBSTEPS: usize = 8;

/// One synthetic track: recorded positions (with localisation noise), the true
/// heading and turning sign at each frame.
#[derive(Debug, Clone)]
pub struct SynthTrack {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub theta: Vec<f64>,
    pub sign: Vec<i8>,
    /// Number of direction switches that happened.
    pub n_switches: usize,
}

/// Simulate one track from stream `index` of `seed`.
pub fn simulate_track(p: &SynthParams, seed: u64, index: u64) -> SynthTrack {
    let mut rng = rng_for(seed, index);
    let dt = 1.0 / p.fps;
    let n = (p.duration * p.fps).round().max(1.0) as usize + 1;
    let h = dt / SUBSTEPS as f64;
    let exp = (p.lambda > 0.0).then(|| Exp::new(p.lambda).expect("lambda > 0"));
    let draw_wait = |rng: &mut rand_chacha::ChaCha8Rng| match &exp {
        Some(e) => e.sample(rng),
        None => f64::INFINITY,
    };
    let mut theta: f64 = rng.gen::<f64>() * std::f64::consts::TAU;
    let mut s: f64 = if rng.gen::<bool>() { 1.0 } else { -1.0 };
    let mut next_switch = draw_wait(&mut rng);
    let (mut x, mut y) = (0.0f64, 0.0f64);
    let mut t = 0.0f64;
    let rot_sd = (2.0 * p.rot_noise * h).sqrt();
    let tr_sd = (2.0 * p.trans_noise * h).sqrt();
    let mut out = SynthTrack {
        x: Vec::with_capacity(n),
        y: Vec::with_capacity(n),
        theta: Vec::with_capacity(n),
        sign: Vec::with_capacity(n),
        n_switches: 0,
    };
    let mut record = |x: f64, y: f64, theta: f64, s: f64, rng: &mut rand_chacha::ChaCha8Rng| {
        let ex: f64 = rng.sample(StandardNormal);
        let ey: f64 = rng.sample(StandardNormal);
        out.x.push(x + p.pos_noise * ex);
        out.y.push(y + p.pos_noise * ey);
        out.theta.push(theta);
        out.sign.push(if s > 0.0 { 1 } else { -1 });
    };
    record(x, y, theta, s, &mut rng);
    for _ in 1..n {
        for _ in 0..SUBSTEPS {
            let t_end = t + h;
            // Exact drift over the sub-step, switching at the drawn times.
            let mut drift = 0.0;
            let mut tc = t;
            while next_switch < t_end {
                drift += s * (next_switch - tc);
                tc = next_switch;
                s = -s;
                out.n_switches += 1;
                next_switch += draw_wait(&mut rng);
            }
            drift += s * (t_end - tc);
            let z: f64 = rng.sample(StandardNormal);
            let theta_new = theta + p.alpha * drift + rot_sd * z;
            let (s0, c0) = theta.sin_cos();
            let (s1, c1) = theta_new.sin_cos();
            let bx: f64 = rng.sample(StandardNormal);
            let by: f64 = rng.sample(StandardNormal);
            x += 0.5 * p.speed * h * (c0 + c1) + tr_sd * bx;
            y += 0.5 * p.speed * h * (s0 + s1) + tr_sd * by;
            theta = theta_new;
            t = t_end;
        }
        record(x, y, theta, s, &mut rng);
    }
    out
}

/// Simulate `count` tracks in parallel (deterministic: track k uses stream k).
pub fn simulate_tracks(p: &SynthParams, count: usize, seed: u64) -> Vec<SynthTrack> {
    (0..count as u64)
        .into_par_iter()
        .map(|k| simulate_track(p, seed, k))
        .collect()
}

/// Write tracks as a TrackMate 7 spot table (four header rows, mm and s).
pub fn write_trackmate_csv(
    w: &mut dyn std::io::Write,
    tracks: &[SynthTrack],
    fps: f64,
) -> std::io::Result<()> {
    writeln!(
        w,
        "LABEL,ID,TRACK_ID,QUALITY,POSITION_X,POSITION_Y,POSITION_Z,POSITION_T,FRAME"
    )?;
    writeln!(w, "Label,Spot ID,Track ID,Quality,X,Y,Z,T,Frame")?;
    writeln!(w, "Label,Spot ID,Track ID,Quality,X,Y,Z,T,Frame")?;
    writeln!(w, ",,,(quality),(mm),(mm),(mm),(sec),")?;
    let mut id = 0usize;
    for (k, tr) in tracks.iter().enumerate() {
        for f in 0..tr.x.len() {
            writeln!(
                w,
                "ID{id},{id},{k},1.0,{:.9},{:.9},0.0,{:.9},{f}",
                tr.x[f],
                tr.y[f],
                f as f64 / fps
            )?;
            id += 1;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> SynthParams {
        SynthParams {
            alpha: 2.0,
            lambda: 0.5,
            speed: 3.0,
            rot_noise: 0.0,
            trans_noise: 0.0,
            pos_noise: 0.0,
            fps: 50.0,
            duration: 200.0,
        }
    }

    #[test]
    fn noise_free_heading_follows_the_drift_and_speed_is_exact() {
        let p = SynthParams {
            lambda: 0.0,
            ..base()
        };
        let tr = simulate_track(&p, 1, 0);
        let n = tr.theta.len();
        let s = tr.sign[0] as f64;
        let dtheta = tr.theta[n - 1] - tr.theta[0];
        assert!((dtheta - s * p.alpha * p.duration).abs() < 1e-9);
        // Chord of a circle of radius v/alpha over one frame; the trapezoidal rule's
        // relative error is ~(alpha h)^2 / 12 = 2e-6 here.
        let chord = (tr.x[1] - tr.x[0]).hypot(tr.y[1] - tr.y[0]);
        let r = p.speed / p.alpha;
        let exact = 2.0 * r * (p.alpha / p.fps / 2.0).sin();
        assert!((chord - exact).abs() < 1e-5 * exact, "{chord} vs {exact}");
    }

    #[test]
    fn switch_count_and_rotational_diffusion_match_the_model() {
        let p = SynthParams {
            rot_noise: 0.3,
            ..base()
        };
        let trs = simulate_tracks(&p, 20, 9);
        let switches: usize = trs.iter().map(|t| t.n_switches).sum();
        let expect = p.lambda * p.duration * 20.0;
        // Poisson: sd = sqrt(2000) ~ 45
        assert!(
            (switches as f64 - expect).abs() < 4.0 * expect.sqrt(),
            "{switches}"
        );
        // E[theta(t)^2] from the supplement's rotation-index formula, at t = 10 s.
        let t = 10.0;
        let k = (t * p.fps) as usize;
        let mut m2 = 0.0;
        let mut cnt = 0.0;
        for tr in &trs {
            let mut i = 0;
            while i + k < tr.theta.len() {
                let d = tr.theta[i + k] - tr.theta[i];
                m2 += d * d;
                cnt += 1.0;
                i += k;
            }
        }
        m2 /= cnt;
        let (a, l, dr) = (p.alpha, p.lambda, p.rot_noise);
        let exact =
            (2.0 * dr + a * a / l) * t - a * a / (2.0 * l * l) * (1.0 - (-2.0 * l * t).exp());
        assert!((m2 / exact - 1.0).abs() < 0.1, "{m2} vs {exact}");
    }

    #[test]
    fn tracks_are_reproducible_per_stream() {
        let p = base();
        let a = simulate_tracks(&p, 3, 5);
        let b = simulate_track(&p, 5, 2);
        assert_eq!(a[2].x, b.x);
        assert_ne!(a[1].x, b.x);
    }
}

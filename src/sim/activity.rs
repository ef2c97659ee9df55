//! The active head force and the thermal noise (supplement "3D Worm head dynamics").
//!
//! Each worm's head carries F_act = q n_theta + xi_F with n_theta = (cos theta,
//! sin theta, 0); theta turns at (-1)^S alpha plus rotational noise sqrt(2 D_R) dW, and
//! S switches as a Poisson process of rate lambda = alpha / (2 pi gamma). Per step the
//! switch happens with probability 1 - exp(-lambda dt) (exact for a Poisson process
//! sampled at the step), theta advances by an Euler-Maruyama step, and white noise of
//! strength D becomes a force sqrt(2 D / dt) N(0, 1) held over the step. The thermal
//! force density noise (D_b) and torque density noise (D_tw) are integrated over each
//! vertex's Voronoi length and each edge's rest length.
//!
//! Every draw of rod r at step k comes from its own stream `rng_for(seed, k * 2^20 + r)`,
//! so a run is identical for any thread count and resumes bit for bit from a
//! checkpoint without storing generator state.

use super::params::{HeadEnd, Params};
use super::rod::RodSystem;
use crate::tangle::P3;
use crate::util::rng_for;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Heading and turning sense of one head.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Head {
    /// Direction angle theta of n_theta in the xy-plane.
    pub theta: f64,
    /// (-1)^S: +1 turning anticlockwise, -1 clockwise.
    pub sign: f64,
}

/// State of all heads (one per rod).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Activity {
    pub heads: Vec<Head>,
}

const STEP_STRIDE: u64 = 1 << 20;

impl Activity {
    /// Heads start pointing along the head tangent's horizontal projection (outward
    /// along the worm); the initial turning sense S_0 ~ Bernoulli(1/2).
    pub fn new(sys: &RodSystem, seed: u64) -> Self {
        let heads = sys
            .rods
            .iter()
            .enumerate()
            .map(|(r, rod)| {
                let mut rng = rng_for(seed, u64::MAX - r as u64);
                let (h, prev) = if rod.head == 0 {
                    (rod.v0, rod.v0 + 1)
                } else {
                    (rod.v0 + rod.n - 1, rod.v0 + rod.n - 2)
                };
                let d = sys.x[h] - sys.x[prev];
                let theta = if d.x.hypot(d.y) > 1e-9 {
                    d.y.atan2(d.x)
                } else {
                    rng.gen::<f64>() * std::f64::consts::TAU
                };
                let sign = if rng.gen::<bool>() { 1.0 } else { -1.0 };
                Head { theta, sign }
            })
            .collect();
        Activity { heads }
    }

    /// Add this step's head forces and thermal noise to `f` / `tau`, and advance the
    /// heads' direction by one step. `step` is the index of the step being taken.
    pub(crate) fn forces(
        &mut self,
        sys: &RodSystem,
        p: &Params,
        step: u64,
        f: &mut [P3],
        tau: &mut [f64],
    ) {
        let dt = p.dt;
        let lambda = p.lambda();
        let p_switch = if lambda.is_finite() {
            1.0 - (-lambda * dt).exp()
        } else {
            0.5
        };
        let sf = (2.0 * p.d_f / dt).sqrt();
        let sr = (2.0 * p.d_r * dt).sqrt();
        let sb = 2.0 * p.d_b / dt;
        let stw = 2.0 * p.d_tw / dt;
        let thermal = p.d_b > 0.0 || p.d_tw > 0.0;
        for (r, rod) in sys.rods.iter().enumerate() {
            let mut rng = rng_for(p.seed, step.wrapping_mul(STEP_STRIDE) + r as u64);
            if p.activity {
                let hd = &mut self.heads[r];
                let idx = rod.v0 + rod.head;
                let n = P3::new(hd.theta.cos(), hd.theta.sin(), 0.0);
                let xi = P3::new(
                    rng.sample(StandardNormal),
                    rng.sample(StandardNormal),
                    rng.sample(StandardNormal),
                );
                f[idx] += n * p.q + xi * sf;
                if rng.gen::<f64>() < p_switch {
                    hd.sign = -hd.sign;
                }
                let z: f64 = rng.sample(StandardNormal);
                hd.theta += hd.sign * p.alpha * dt + sr * z;
            }
            if thermal {
                for i in rod.vertices() {
                    let s = (sb * sys.voronoi[i]).sqrt();
                    let xi = P3::new(
                        rng.sample(StandardNormal),
                        rng.sample(StandardNormal),
                        rng.sample(StandardNormal),
                    );
                    f[i] += xi * s;
                }
                for e in rod.edges() {
                    let z: f64 = rng.sample(StandardNormal);
                    tau[e] += z * (stw * sys.rest_len[e]).sqrt();
                }
            }
        }
    }
}

/// Choose head ends: `first`, `last` (the authors' convention) or a seeded coin per worm.
pub(crate) fn assign_heads(sys: &mut RodSystem, head: HeadEnd, seed: u64) {
    for (r, rod) in sys.rods.iter_mut().enumerate() {
        rod.head = match head {
            HeadEnd::First => 0,
            HeadEnd::Last => rod.n - 1,
            HeadEnd::Random => {
                if rng_for(seed ^ 0x4ead, r as u64).gen::<bool>() {
                    0
                } else {
                    rod.n - 1
                }
            }
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_statistics_follow_the_telegraph_process() {
        // One head, no noise: E[theta^2] = (2 D_R + alpha^2 / lambda) t - alpha^2 / (2 lambda^2) (1 - e^{-2 lambda t}).
        let pts: Vec<P3> = (0..3).map(|i| P3::new(i as f64, 0.0, 1.0)).collect();
        let sys = RodSystem::from_polylines(&[(0, pts)], 1.0, 1.0, 1.0);
        let mut p = Params::tangling();
        p.d_b = 0.0;
        p.d_tw = 0.0;
        p.dt = 1e-3;
        let t_end = 1.0;
        let steps = (t_end / p.dt) as u64;
        let runs = 400;
        let mut m2 = 0.0;
        let mut f = vec![P3::zeros(); 3];
        let mut tau = vec![0.0; 2];
        for run in 0..runs {
            p.seed = run;
            let mut a = Activity::new(&sys, run);
            let th0 = a.heads[0].theta;
            for k in 0..steps {
                a.forces(&sys, &p, k, &mut f, &mut tau);
            }
            m2 += (a.heads[0].theta - th0).powi(2);
        }
        m2 /= runs as f64;
        let (al, la, dr) = (p.alpha, p.lambda(), p.d_r);
        let expect = (2.0 * dr + al * al / la) * t_end
            - al * al / (2.0 * la * la) * (1.0 - (-2.0 * la * t_end).exp());
        // Monte Carlo error of a chi-square-like variable over 400 runs: ~10 %.
        assert!((m2 - expect).abs() < 0.2 * expect, "{m2} vs {expect}");
    }
}

//! Elastic forces and torques: minus the gradient of the discrete stretching,
//! bending and twisting energies of Bergou et al. (2008).
//!
//! Per rod, with edges e_j, lengths l_j, rest lengths l0_j and rest Voronoi lengths
//! lbar_i at interior vertices:
//!
//! - stretching  E_s = sum_j  EA/2 (l_j / l0_j - 1)^2 l0_j  (the supplement's
//!   1/2 EA int (|x'| - 1)^2 ds);
//! - bending     E_b = sum_i  E_b I / 2 |kb_i|^2 / lbar_i, with the discrete curvature
//!   binormal kb_i = 2 e_{i-1} x e_i / (l_{i-1} l_i + e_{i-1} . e_i) (|kb| = 2 tan(phi/2),
//!   so |kb| / lbar -> kappa); worms are naturally straight;
//! - twisting    E_tw = sum_i  mu_b J / 2 m_i^2 / lbar_i, with the integrated twist
//!   m_i = theta_i - theta_{i-1} + reference twist_i (reference frames carried by
//!   parallel transport in time, [`super::rod`]).
//!
//! Forces are exact derivatives (tests compare them with finite differences of the
//! energy), so the conservative part of the integrator conserves energy. Rods are
//! independent, so the work is split over rods and is deterministic whatever the
//! number of threads.

use super::params::Params;
use super::rod::{split_per_rod, Rod, RodSystem};
use crate::tangle::P3;
use rayon::prelude::*;

/// Material constants the force loop needs.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Moduli {
    pub ea: f64,
    pub ebi: f64,
    pub muj: f64,
}

impl Moduli {
    pub(crate) fn from_params(p: &Params) -> Self {
        Moduli {
            ea: p.e * p.area(),
            ebi: p.e_b * p.inertia_i(),
            muj: p.mu_b() * p.inertia_j(),
        }
    }
}

/// Energy split by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ElasticEnergy {
    pub stretch: f64,
    pub bend: f64,
    pub twist: f64,
}

impl ElasticEnergy {
    pub(crate) fn total(&self) -> f64 {
        self.stretch + self.bend + self.twist
    }
}

/// Forces on one rod's vertices and torques on its edges; returns the energy and the
/// extreme stretch ratios (min, max of l / l0) seen.
fn rod_forces(
    sys: &RodSystem,
    rod: &Rod,
    m: &Moduli,
    f: &mut [P3],
    tau: &mut [f64],
) -> (ElasticEnergy, f64, f64) {
    let x = &sys.x[rod.vertices()];
    let n = rod.n;
    let mut en = ElasticEnergy::default();
    let (mut smin, mut smax) = (f64::INFINITY, 0.0f64);
    f.iter_mut().for_each(|v| *v = P3::zeros());
    tau.iter_mut().for_each(|v| *v = 0.0);
    // Stretching.
    for k in 0..n - 1 {
        let e = x[k + 1] - x[k];
        let l = e.norm();
        let l0 = sys.rest_len[rod.e0 + k];
        let s = l / l0;
        smin = smin.min(s);
        smax = smax.max(s);
        en.stretch += 0.5 * m.ea * (s - 1.0) * (s - 1.0) * l0;
        let g = e * (m.ea * (s - 1.0) / l);
        f[k] += g;
        f[k + 1] -= g;
    }
    // Bending and twisting at interior vertices.
    for k in 1..n - 1 {
        let e0 = x[k] - x[k - 1];
        let e1 = x[k + 1] - x[k];
        let l0 = e0.norm();
        let l1 = e1.norm();
        let denom = l0 * l1 + e0.dot(&e1);
        let kb = e0.cross(&e1) * (2.0 / denom);
        let kb2 = kb.norm_squared();
        let lbar = sys.voronoi[rod.v0 + k];
        let c = m.ebi / lbar;
        en.bend += 0.5 * c * kb2;
        // dE/de0 and dE/de1 of E = c/2 |kb|^2.
        let de0 = (e1.cross(&kb) * 2.0 - (e0 * (l1 / l0) + e1) * kb2) * (c / denom);
        let de1 = (kb.cross(&e0) * 2.0 - (e1 * (l0 / l1) + e0) * kb2) * (c / denom);
        f[k - 1] += de0;
        f[k] += de1 - de0;
        f[k + 1] -= de1;
        // Twist.
        if m.muj > 0.0 {
            let e = rod.e0 + k;
            let mt = sys.theta[e] - sys.theta[e - 1] + sys.ref_twist[rod.v0 + k];
            let g = m.muj * mt / lbar;
            en.twist += 0.5 * g * mt;
            tau[k] -= g;
            tau[k - 1] += g;
            // d m / d e0 = kb / (2 l0), d m / d e1 = kb / (2 l1) (Bergou et al. 2010).
            let dm0 = kb * (0.5 / l0);
            let dm1 = kb * (0.5 / l1);
            f[k - 1] += dm0 * g;
            f[k] += (dm1 - dm0) * g;
            f[k + 1] -= dm1 * g;
        }
    }
    (en, smin, smax)
}

/// Result of one evaluation over all rods.
#[derive(Debug, Clone, Copy)]
pub struct ElasticReport {
    pub energy: ElasticEnergy,
    pub min_stretch: f64,
    pub max_stretch: f64,
}

/// Elastic forces `f` (per vertex) and torques `tau` (per edge) of the whole system.
pub(crate) fn elastic_forces(
    sys: &RodSystem,
    m: &Moduli,
    f: &mut [P3],
    tau: &mut [f64],
) -> ElasticReport {
    let (mut fs, mut ts) = split_per_rod(&sys.rods, f, tau);
    let work = |((rod, fr), tr): ((&Rod, &mut &mut [P3]), &mut &mut [f64])| {
        rod_forces(sys, rod, m, fr, tr)
    };
    let parts: Vec<(ElasticEnergy, f64, f64)> = if sys.n_vertices() >= 4096 {
        sys.rods
            .par_iter()
            .zip(fs.par_iter_mut())
            .zip(ts.par_iter_mut())
            .map(work)
            .collect()
    } else {
        sys.rods
            .iter()
            .zip(fs.iter_mut())
            .zip(ts.iter_mut())
            .map(work)
            .collect()
    };
    let mut rep = ElasticReport {
        energy: ElasticEnergy::default(),
        min_stretch: f64::INFINITY,
        max_stretch: 0.0,
    };
    for (e, lo, hi) in parts {
        rep.energy.stretch += e.stretch;
        rep.energy.bend += e.bend;
        rep.energy.twist += e.twist;
        rep.min_stretch = rep.min_stretch.min(lo);
        rep.max_stretch = rep.max_stretch.max(hi);
    }
    rep
}

/// Total elastic energy of the current state.
pub(crate) fn elastic_energy(sys: &RodSystem, m: &Moduli) -> ElasticEnergy {
    let mut f = vec![P3::zeros(); sys.n_vertices()];
    let mut t = vec![0.0; sys.n_edges()];
    elastic_forces(sys, m, &mut f, &mut t).energy
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn wiggly_rod() -> RodSystem {
        let mut rng = crate::util::rng_for(3, 0);
        let pts: Vec<P3> = (0..9)
            .map(|i| {
                let s = i as f64 * 0.6;
                P3::new(s, 0.3 * (s * 0.9).sin(), 0.2 * (s * 0.7).cos())
                    + P3::new(rng.gen::<f64>(), rng.gen::<f64>(), rng.gen::<f64>()) * 0.05
            })
            .collect();
        let mut sys = RodSystem::from_polylines(&[(0, pts)], 1.0, 1.0, 1.0);
        // Stretch the rest lengths a little and twist the material frames.
        for l in sys.rest_len.iter_mut() {
            *l *= 0.97;
        }
        for (k, th) in sys.theta.iter_mut().enumerate() {
            *th = 0.3 * (k as f64).sin();
        }
        sys
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn forces_are_minus_the_energy_gradient() {
        let m = Moduli {
            ea: 50.0,
            ebi: 3.0,
            muj: 2.0,
        };
        let sys = wiggly_rod();
        let mut f = vec![P3::zeros(); sys.n_vertices()];
        let mut tau = vec![0.0; sys.n_edges()];
        elastic_forces(&sys, &m, &mut f, &mut tau);
        let eps = 1e-6;
        for i in 0..sys.n_vertices() {
            for c in 0..3 {
                let energy_at = |d: f64| {
                    let mut s = sys.clone();
                    s.x[i][c] += d;
                    s.update_frames();
                    elastic_energy(&s, &m).total()
                };
                let fd = -(energy_at(eps) - energy_at(-eps)) / (2.0 * eps);
                assert!(
                    (fd - f[i][c]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "vertex {i} comp {c}: fd {fd} vs {}",
                    f[i][c]
                );
            }
        }
        for e in 0..sys.n_edges() {
            let energy_at = |d: f64| {
                let mut s = sys.clone();
                s.theta[e] += d;
                elastic_energy(&s, &m).total()
            };
            let fd = -(energy_at(eps) - energy_at(-eps)) / (2.0 * eps);
            assert!((fd - tau[e]).abs() < 1e-6 * (1.0 + fd.abs()), "edge {e}");
        }
        // Internal forces: no net force on the rod.
        let net: P3 = f.iter().sum();
        assert!(net.norm() < 1e-9);
    }

    #[test]
    fn bending_energy_of_a_circular_arc_matches_the_continuum() {
        // Arc of radius R: E_b = EI/2 * L / R^2 in the limit of fine links.
        let r = 5.0;
        let n = 400;
        let phi = 1.5;
        let pts: Vec<P3> = (0..n)
            .map(|i| {
                let a = phi * i as f64 / (n - 1) as f64;
                P3::new(r * a.cos(), r * a.sin(), 0.0)
            })
            .collect();
        let sys = RodSystem::from_polylines(&[(0, pts)], 1.0, 1.0, 1.0);
        let m = Moduli {
            ea: 1.0,
            ebi: 2.0,
            muj: 0.0,
        };
        let e = elastic_energy(&sys, &m);
        let len_interior = r * phi * (n - 2) as f64 / (n - 1) as f64;
        let expect = 0.5 * 2.0 * len_interior / (r * r);
        assert!(
            (e.bend - expect).abs() < 1e-3 * expect,
            "{} vs {expect}",
            e.bend
        );
        assert!(e.stretch.abs() < 1e-20);
    }
}

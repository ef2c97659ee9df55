//! The tangling index T (main text eq. 3; supplement "Mean-field tangling model").
//!
//! One trajectory: start uniformly in a unit cell with a uniform heading, run the head
//! SDE for the time the head needs to travel one worm length, (L/l) / R in turns.
//! Obstacles p within the contact threshold r of the path (exact point-segment
//! distance, strict `< r`) are in contact; their contact winding is cW_p = |W_p|,
//! every other obstacle has cW_p = 0. The trajectory's score is the number of
//! obstacles with cW_p > 1 (the Heaviside step of eq. 3 is strict), and T is the mean
//! score over trajectories, reported with its standard error.
//!
//! Only obstacles in contact can score, so the work is: one box query per path
//! segment (the segment's box widened by r) to find contacts, then one exact winding
//! number per contact from the chunked crossing count of [`super::winding`]. Nothing
//! is proportional to the size of the obstacle set.

use super::obstacles::{sample_heading, Obstacles};
use super::sde::{mean_stderr, simulate_path, Gait, DEFAULT_STEP};
use super::winding::{segment_point_distance, ChunkedPath};
use crate::error::{Error, Result};
use rand::Rng;

/// Everything that fixes T besides the obstacle set.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Settings {
    /// Chirality number gamma.
    pub gamma: f64,
    /// Loop number R = v / (alpha l).
    pub loop_number: f64,
    /// Rotational noise D_R / alpha.
    pub noise: f64,
    /// Contact threshold r / l.
    pub contact: f64,
    /// Worm length L / l.
    pub length: f64,
    /// Integration step in turns (dimensionless time).
    pub step: f64,
}

impl Settings {
    /// The paper's Fig. 4C settings (D_R/alpha = 0.4, r/l = 1/3, L/l = 25) at (gamma, R).
    pub fn paper(gamma: f64, loop_number: f64) -> Settings {
        Settings {
            gamma,
            loop_number,
            noise: 0.4,
            contact: 1.0 / 3.0,
            length: 25.0,
            step: DEFAULT_STEP,
        }
    }

    pub(crate) fn gait(&self) -> Gait {
        Gait {
            gamma: self.gamma,
            loop_number: self.loop_number,
            noise: self.noise,
        }
    }

    /// Run time in turns: one worm length at speed R, (L / l) / R.
    pub(crate) fn duration(&self) -> f64 {
        self.length / self.loop_number
    }

    /// Refuse settings the model is not defined for, naming the option to change.
    pub fn validate(&self) -> Result<()> {
        let check = |ok: bool, what: &str| -> Result<()> {
            if ok {
                Ok(())
            } else {
                Err(Error::Invalid(what.to_string()))
            }
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        check(
            pos(self.gamma),
            &format!(
                "--gamma (gamma= in Python) must be a positive number, got {}",
                self.gamma
            ),
        )?;
        check(
            pos(self.loop_number),
            &format!(
                "--loop-number (loop_number= in Python) must be a positive number, got {}",
                self.loop_number
            ),
        )?;
        check(
            self.noise.is_finite() && self.noise >= 0.0,
            &format!(
                "--noise (noise= in Python) must be zero or positive, got {}",
                self.noise
            ),
        )?;
        check(
            pos(self.contact),
            &format!(
                "--contact (contact= in Python) must be positive, got {}",
                self.contact
            ),
        )?;
        check(
            pos(self.length),
            &format!(
                "--length (length= in Python) must be positive, got {}",
                self.length
            ),
        )?;
        check(
            pos(self.step) && self.step <= 1.0,
            &format!(
                "--step (step= in Python) must be in (0, 1] turns, got {}",
                self.step
            ),
        )?;
        let steps = self.duration() / self.step;
        check(
            steps < 2e7,
            &format!(
                "a trajectory would need {steps:.3e} steps (L/l / R / step): raise the step or the loop number"
            ),
        )?;
        Ok(())
    }
}

/// A Monte Carlo estimate with its standard error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    pub mean: f64,
    pub stderr: f64,
    pub samples: usize,
}

/// Reusable buffers for trajectories (one per thread).
#[derive(Debug, Default)]
pub struct Workspace {
    path: Vec<[f64; 2]>,
    chunks: ChunkedPath,
    contacts: Vec<(u64, [f64; 2])>,
}

/// An obstacle in contact with a trajectory and its winding number W_p.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ContactWinding {
    pub position: [f64; 2],
    pub winding: f64,
}

/// One trajectory with everything needed to draw it (Fig. S5D-F).
#[derive(Debug, Clone)]
pub struct Trajectory {
    pub path: Vec<[f64; 2]>,
    /// Obstacles within r of the path with their W_p (cW_p = |W_p|).
    pub contacts: Vec<ContactWinding>,
    /// Number of obstacles with cW_p > 1.
    pub score: usize,
}

/// Obstacles within `r` of the polyline `path` (exact point-segment distance), each
/// once, found by one box query per segment.
fn find_contacts(path: &[[f64; 2]], obs: &Obstacles, r: f64, contacts: &mut Vec<(u64, [f64; 2])>) {
    contacts.clear();
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let bx = [
            a[0].min(b[0]) - r,
            a[0].max(b[0]) + r,
            a[1].min(b[1]) - r,
            a[1].max(b[1]) + r,
        ];
        obs.for_each_in_box(bx, |key, p| {
            if segment_point_distance(a, b, p) < r && !contacts.iter().rev().any(|c| c.0 == key) {
                contacts.push((key, p));
            }
        });
    }
}

/// Simulate one trajectory into `ws` and find its contacts; the path, contacts and
/// chunk index are left in `ws`.
fn run_into<R: Rng + ?Sized>(s: &Settings, obs: &Obstacles, rng: &mut R, ws: &mut Workspace) {
    let x0 = obs.sample_start(rng);
    let th0 = sample_heading(rng);
    simulate_path(&s.gait(), x0, th0, s.duration(), s.step, rng, &mut ws.path);
    find_contacts(&ws.path, obs, s.contact, &mut ws.contacts);
    ws.chunks.rebuild(&ws.path);
}

/// The contact windings of a given path: every obstacle within `contact` of it with
/// its W_p (cW_p = |W_p|; all other obstacles have cW_p = 0).
pub fn path_contacts(path: &[[f64; 2]], obs: &Obstacles, contact: f64) -> Vec<ContactWinding> {
    let mut contacts = Vec::new();
    find_contacts(path, obs, contact, &mut contacts);
    let chunks = ChunkedPath::new(path);
    contacts
        .iter()
        .map(|c| ContactWinding {
            position: c.1,
            winding: chunks.winding_number(path, c.1),
        })
        .collect()
}

/// The score of one random trajectory: the number of obstacles with cW_p > 1.
pub(crate) fn trajectory_score<R: Rng + ?Sized>(
    s: &Settings,
    obs: &Obstacles,
    rng: &mut R,
    ws: &mut Workspace,
) -> usize {
    run_into(s, obs, rng, ws);
    ws.contacts
        .iter()
        .filter(|c| ws.chunks.winding_number(&ws.path, c.1).abs() > 1.0)
        .count()
}

/// One random trajectory with its path and contact windings, for figures.
pub fn trajectory<R: Rng + ?Sized>(s: &Settings, obs: &Obstacles, rng: &mut R) -> Trajectory {
    let mut ws = Workspace::default();
    run_into(s, obs, rng, &mut ws);
    let contacts: Vec<ContactWinding> = ws
        .contacts
        .iter()
        .map(|c| ContactWinding {
            position: c.1,
            winding: ws.chunks.winding_number(&ws.path, c.1),
        })
        .collect();
    let score = contacts.iter().filter(|c| c.winding.abs() > 1.0).count();
    Trajectory {
        path: ws.path,
        contacts,
        score,
    }
}

/// T from `samples` trajectories drawn sequentially from one random stream.
pub fn tangling_index<R: Rng + ?Sized>(
    s: &Settings,
    obs: &Obstacles,
    samples: usize,
    rng: &mut R,
    ws: &mut Workspace,
) -> Estimate {
    let scores: Vec<f64> = (0..samples)
        .map(|_| trajectory_score(s, obs, rng, ws) as f64)
        .collect();
    let (mean, stderr) = mean_stderr(&scores);
    Estimate {
        mean,
        stderr,
        samples,
    }
}

/// Samples per random stream in [`tangling_index_parallel`].
pub const BLOCK: usize = 64;

/// T from `samples` trajectories in parallel: block b of [`BLOCK`] trajectories draws
/// from `rng_for(seed, b)`, so the result does not depend on the thread count.
pub fn tangling_index_parallel(
    s: &Settings,
    obs: &Obstacles,
    samples: usize,
    seed: u64,
) -> Estimate {
    use rayon::prelude::*;
    let blocks = samples.div_ceil(BLOCK);
    let pb = crate::util::progress(samples as u64, "trajectories");
    let scores: Vec<f64> = (0..blocks)
        .into_par_iter()
        .flat_map_iter(|b| {
            let mut rng = crate::util::rng_for(seed, b as u64);
            let mut ws = Workspace::default();
            let n = BLOCK.min(samples - b * BLOCK);
            let v: Vec<f64> = (0..n)
                .map(|_| trajectory_score(s, obs, &mut rng, &mut ws) as f64)
                .collect();
            pb.inc(n as u64);
            v
        })
        .collect();
    pb.finish_and_clear();
    let (mean, stderr) = mean_stderr(&scores);
    Estimate {
        mean,
        stderr,
        samples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meanfield::obstacles::Lattice;
    use crate::meanfield::winding::{min_distance, winding_number};
    use crate::util::rng_for;

    #[test]
    fn contacts_and_scores_match_a_brute_force_scan() {
        // Brute force: every lattice point in the path's bounding box, exact polyline
        // distance and the atan2 winding sum.
        for (lat, g, r) in [
            (Lattice::Square, 1.0, 0.8),
            (Lattice::Triangular, 0.3, 1.5),
            (Lattice::Square, 3.0, 0.4),
        ] {
            let s = Settings {
                step: 0.1,
                ..Settings::paper(g, r)
            };
            let obs = Obstacles::Lattice(lat);
            let mut rng = rng_for(9, 0);
            for _ in 0..20 {
                let t = trajectory(&s, &obs, &mut rng);
                let b = crate::meanfield::winding::bounds(&t.path);
                let mut want = Vec::new();
                obs.for_each_in_box([b[0] - 1.0, b[1] + 1.0, b[2] - 1.0, b[3] + 1.0], |_, p| {
                    if min_distance(&t.path, p) < s.contact {
                        want.push((p, winding_number(&t.path, p)));
                    }
                });
                assert_eq!(t.contacts.len(), want.len());
                for (p, w) in &want {
                    let c = t
                        .contacts
                        .iter()
                        .find(|c| c.position == *p)
                        .expect("contact missed");
                    assert!((c.winding - w).abs() < 1e-9, "{} vs {w}", c.winding);
                }
                let score = want.iter().filter(|(_, w)| w.abs() > 1.0).count();
                assert_eq!(t.score, score);
            }
        }
    }

    #[test]
    fn parallel_estimate_is_independent_of_threads() {
        let s = Settings::paper(1.0, 1.5);
        let obs = Obstacles::Lattice(Lattice::Square);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| tangling_index_parallel(&s, &obs, 200, 4));
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap()
            .install(|| tangling_index_parallel(&s, &obs, 200, 4));
        assert_eq!(one, two);
        assert!(one.mean > 0.0 && one.stderr > 0.0);
    }

    #[test]
    fn straight_fast_worms_do_not_tangle_and_looping_ones_do() {
        // R = 20: the head crosses 25 spacings on a nearly straight line, winding less
        // than once round anything. gamma = 5, R = 0.6: coherent loops the size of a
        // cell, many obstacles wound round more than once.
        let obs = Obstacles::Lattice(Lattice::Square);
        let mut ws = Workspace::default();
        let mut rng = rng_for(2, 0);
        let straight = tangling_index(&Settings::paper(5.0, 20.0), &obs, 300, &mut rng, &mut ws);
        assert!(straight.mean < 0.2, "{straight:?}");
        let loopy = tangling_index(&Settings::paper(5.0, 0.6), &obs, 300, &mut rng, &mut ws);
        assert!(loopy.mean > 2.0, "{loopy:?}");
    }

    #[test]
    fn bad_settings_are_refused() {
        assert!(Settings::paper(0.0, 1.0).validate().is_err());
        assert!(Settings::paper(1.0, -1.0).validate().is_err());
        assert!(Settings::paper(f64::NAN, 1.0).validate().is_err());
        assert!(Settings::paper(1.0, 1e-9).validate().is_err());
        assert!(Settings::paper(1.0, 1.0).validate().is_ok());
    }
}

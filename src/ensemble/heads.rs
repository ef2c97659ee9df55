//! Head tracks of a run and the gait measured on them, as the SI places its
//! simulations on the phase diagram: turning rate alpha, switching rate lambda and head
//! speed v fitted on the simulated heads with the fit-gait estimators.
//!
//! [`HeadTracks`] records every worm's head (x, y) every few steps (the head force is
//! horizontal; the gait model is planar) and keeps what it has recorded in every
//! checkpoint, so a resumed run fits the same tracks as an uninterrupted one. The
//! interval is set by the driven turning, about 0.05 rad a sample, because the
//! estimators need several samples a turn: a track sampled once a radian or more
//! aliases the turning (the high-speed runs, alpha = 300 pi over 80 000 steps, were
//! sampled at 0.94 rad when the interval was stretched to fit the sample cap over the
//! whole run, and the fit found 4.4 rad a time unit or nothing). When the run is
//! longer than [`MAX_SAMPLES`] samples, the track stops there: it covers the start of
//! the run rather than all of it, the cap keeping checkpoints small. At the
//! end it writes `head_tracks.csv` (`step,time,worm,x,y`) and `gait.json`: the
//! likelihood estimator's alpha, lambda, v and gamma per worm and their medians. The
//! likelihood fit is used because it needs no cut-off period, which for the paper's
//! recipe is chosen for filmed worms in seconds, not for simulation time units.

use crate::error::{Error, Result};
use crate::gait::{self, tracks};
use crate::sim::observe::{Observer, RunEnd, RunStart};
use crate::sim::rod::RodSystem;
use crate::sim::run::RunStatus;
use serde::{Deserialize, Serialize};

/// Samples per worm the recorder keeps, at most: enough for the estimators (200 rad of
/// driven turning at 0.05 rad a sample, about 32 turns), small enough that checkpoints
/// stay small.
pub const MAX_SAMPLES: usize = 4000;

/// Heading change per sample the recorder aims at (rad): the estimators need several
/// samples per turn.
pub(crate) const RAD_PER_SAMPLE: f64 = 0.05;

/// Steps between samples at step `dt` turning at `alpha`: about [`RAD_PER_SAMPLE`] of
/// driven turning a sample (at least one step), whatever the run's length; a run
/// longer than [`MAX_SAMPLES`] samples is tracked over its first `MAX_SAMPLES` (see
/// the module docs).
pub(crate) fn sample_every(alpha: f64, dt: f64) -> u64 {
    let by_turn = (RAD_PER_SAMPLE / (alpha.abs() * dt)).floor();
    if by_turn.is_finite() && by_turn >= 1.0 {
        by_turn as u64
    } else {
        1
    }
}

/// Recorded samples (what a checkpoint keeps).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Samples {
    every: u64,
    steps: Vec<u64>,
    /// `x[w][k]`, `y[w][k]`: worm w's head at `steps[k]`.
    x: Vec<Vec<f64>>,
    y: Vec<Vec<f64>>,
}

/// Records head tracks; see the module docs.
#[derive(Default)]
pub struct HeadTracks {
    s: Samples,
    dt: f64,
}

const NAME: &str = "head_tracks";

impl HeadTracks {
    fn record(&mut self, sys: &RodSystem) {
        if self.s.steps.last() == Some(&sys.step) || self.s.steps.len() >= MAX_SAMPLES {
            return;
        }
        self.s.steps.push(sys.step);
        for (w, rod) in sys.rods.iter().enumerate() {
            let p = sys.x[rod.v0 + rod.head];
            self.s.x[w].push(p.x);
            self.s.y[w].push(p.y);
        }
    }
}

impl Observer for HeadTracks {
    fn name(&self) -> &str {
        NAME
    }
    fn start(&mut self, run: &RunStart) -> Result<()> {
        let n = run.sys.rods.len();
        self.dt = run.params.dt;
        let every = sample_every(run.params.alpha, run.params.dt);
        self.s = match run.resume.and_then(|(_, ck)| ck.observers.get(NAME)) {
            Some(v) => serde_json::from_value(v.clone()).map_err(|e| {
                Error::Invalid(format!(
                    "checkpoint at step {}: head tracks unreadable ({e}); start the member again (remove its partial directory)",
                    run.sys.step
                ))
            })?,
            None => Samples {
                every,
                steps: Vec::new(),
                x: vec![Vec::new(); n],
                y: vec![Vec::new(); n],
            },
        };
        if run.sys.step % self.s.every == 0 {
            self.record(run.sys);
        }
        Ok(())
    }
    fn after_step(&mut self, sys: &RodSystem) -> Result<()> {
        if sys.step % self.s.every == 0 {
            self.record(sys);
        }
        Ok(())
    }
    fn state(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.s).ok()
    }
    fn outputs(&self, _: &RunStatus) -> Vec<String> {
        vec!["head_tracks.csv".into(), "gait.json".into()]
    }
    fn finish(&mut self, end: &RunEnd) -> Result<()> {
        let mut text = String::from("step,time,worm,x,y\n");
        for (w, rod) in end.sys.rods.iter().enumerate() {
            for (k, &st) in self.s.steps.iter().enumerate() {
                text.push_str(&format!(
                    "{st},{},{},{},{}\n",
                    st as f64 * self.dt,
                    rod.worm_id,
                    self.s.x[w][k],
                    self.s.y[w][k]
                ));
            }
        }
        crate::io::write_bytes_atomic(&end.out.join("head_tracks.csv"), text.as_bytes())?;
        let g = fit(&self.s, self.dt, end.sys);
        crate::io::report::write_report(&end.out.join("gait.json"), &g)
    }
}

/// One worm's fitted gait.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WormGait {
    pub worm: usize,
    pub alpha: f64,
    pub lambda: f64,
    pub speed: f64,
    pub gamma: f64,
}

/// `gait.json` of a run: the likelihood estimator on each head track, and medians
/// over the worms it could fit (absent when none could be). Not `fit-gait`'s
/// gait.json ([`crate::gait::report::GaitReport`]): its own schema keeps the two
/// apart, so `phase-diagram --gaits` refuses this one by name. Read by
/// `ensemble merge` through [`read_run_gait`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunGait {
    pub method: String,
    /// Time between samples.
    pub sample_interval: f64,
    pub samples: usize,
    pub worms_fitted: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_speed: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_gamma: Option<f64>,
    pub worms: Vec<WormGait>,
}

impl crate::io::report::Report for RunGait {
    const SCHEMA: &'static str = "tanglekit.run_gait";
    const VERSION: u64 = 1;
    const WRITTEN_BY: &'static str = "tanglekit simulate";
}

/// Read the `gait.json` of a run, checking its schema and version.
pub fn read_run_gait(path: &std::path::Path) -> Result<RunGait> {
    crate::io::report::read_report(path)
}

fn fit(s: &Samples, dt: f64, sys: &RodSystem) -> RunGait {
    let interval = s.every as f64 * dt;
    let opts = gait::FitOptions {
        methods: gait::Methods {
            paper: false,
            likelihood: true,
        },
        cutoff_scan: Vec::new(),
        ..Default::default()
    };
    let worms: Vec<WormGait> = sys
        .rods
        .iter()
        .enumerate()
        .filter_map(|(w, rod)| {
            let n = s.steps.len();
            let track = tracks::Track {
                id: rod.worm_id as i64,
                n_spots: n,
                duration: n.saturating_sub(1) as f64 * interval,
                segments: vec![tracks::Segment {
                    start_frame: 0,
                    x: s.x[w].clone(),
                    y: s.y[w].clone(),
                }],
                warnings: Vec::new(),
                usable: true,
            };
            let f = gait::fit_track(&track, interval, &opts);
            let (e, _) = f.likelihood?;
            Some(WormGait {
                worm: rod.worm_id,
                alpha: e.alpha,
                lambda: e.lambda,
                speed: e.speed,
                gamma: e.gamma?,
            })
        })
        .collect();
    let med = |get: fn(&WormGait) -> f64| {
        let v: Vec<f64> = worms.iter().map(get).collect();
        gait::median(&v)
    };
    RunGait {
        method: "likelihood".into(),
        sample_interval: interval,
        samples: s.steps.len(),
        worms_fitted: worms.len(),
        median_alpha: med(|w| w.alpha),
        median_lambda: med(|w| w.lambda),
        median_speed: med(|w| w.speed),
        median_gamma: med(|w| w.gamma),
        worms,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_resolve_the_driven_turning_at_any_run_length() {
        // Low speed (tangling preset): 10 pi at dt 1e-4 is 3.1e-3 rad a step, so a
        // sample every 15 steps (0.047 rad).
        assert_eq!(sample_every(10.0 * std::f64::consts::PI, 1e-4), 15);
        // High speed (untangling preset): 300 pi at 5e-5 is 0.047 rad a step, so every
        // step; it was every 20 steps (0.94 rad) when spread over 80 000 steps.
        assert_eq!(sample_every(300.0 * std::f64::consts::PI, 5e-5), 1);
        assert_eq!(sample_every(0.0, 1e-4), 1);
        assert_eq!(sample_every(1e9, 1e-4), 1);
    }
}

//! Tangle spacing l of a run at every saved frame, and its average over the SI's
//! window, which places a member on the phase diagram through R = v / (alpha l).
//!
//! The SI (Fig. S6B, "Simulated tangles") measures l in its simulations as the average
//! between t = 50/alpha and t = 100/alpha: late enough that l has settled from the
//! start, early enough to miss the drop once tangled clusters form. l changes during a
//! run, so [`SpacingTrack`] measures it on every saved frame (`spacing.csv`,
//! `step,time,spacing`) and the window is applied when the ensemble is merged
//! ([`window_mean`]); alpha there is the driven turning rate, the simulation's input,
//! as in the SI ("the parameters alpha, lambda, v can therefore be directly input. On
//! the other hand, l must be measured").
//!
//! l is the one-ended form of [`crate::geometry::spacing`] with each worm's driven head
//! as its end (the SI's definition; its two-ended form is for ultrasound data, where
//! heads cannot be told from tails).

use crate::error::{Error, Result};
use crate::geometry::spacing::{tangle_spacing, End, TangleSpacing};
use crate::sim::observe::{Flow, FrameView, Observer, RunEnd, RunStart};
use crate::sim::rod::RodSystem;
use crate::sim::run::RunStatus;
use serde::{Deserialize, Serialize};

/// l at one saved frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpacingRow {
    pub step: u64,
    pub time: f64,
    pub spacing: f64,
}

/// Mean distance from each worm's head (vertex `heads[w]` of worm w, the first or the
/// last) to the nearest other worm: the SI's l with the ends the simulator drives.
/// `None` when no head end is usable (every one cut, which simulations do not have).
pub(crate) fn head_spacing(ts: &TangleSpacing, sys: &RodSystem) -> Option<f64> {
    let d: Vec<f64> = ts
        .ends
        .iter()
        .filter(|e| !e.cut)
        .filter(|e| {
            sys.rods.get(e.worm).is_some_and(|r| {
                let head_end = if r.head == 0 { End::First } else { End::Last };
                e.end == head_end
            })
        })
        .map(|e| e.distance)
        .collect();
    (!d.is_empty()).then(|| d.iter().sum::<f64>() / d.len() as f64)
}

/// The window of the SI, [50/alpha, 100/alpha], in the run's time units.
pub(crate) fn window(alpha: f64) -> (f64, f64) {
    (50.0 / alpha.abs(), 100.0 / alpha.abs())
}

/// Mean l over the rows with `t0 <= time <= t1`, and how many there were; `None` when
/// the run saved no frame in the window (too short, or too few frames), since an l
/// from outside it is not the SI's.
pub fn window_mean(rows: &[SpacingRow], (t0, t1): (f64, f64)) -> (Option<f64>, usize) {
    // A frame time is step * dt; the tolerance keeps a frame on a window edge in.
    let tol = 1e-9 * t1.abs().max(1.0);
    let inside: Vec<f64> = rows
        .iter()
        .filter(|r| r.time >= t0 - tol && r.time <= t1 + tol)
        .map(|r| r.spacing)
        .collect();
    if inside.is_empty() {
        (None, 0)
    } else {
        (
            Some(inside.iter().sum::<f64>() / inside.len() as f64),
            inside.len(),
        )
    }
}

/// Records l at every saved frame; see the module docs. Kept in every checkpoint, so
/// a resumed run writes the same `spacing.csv` as an uninterrupted one.
#[derive(Default)]
pub struct SpacingTrack {
    rows: Vec<SpacingRow>,
}

const NAME: &str = "spacing";

impl Observer for SpacingTrack {
    fn name(&self) -> &str {
        NAME
    }
    fn start(&mut self, run: &RunStart) -> Result<()> {
        self.rows = match run.resume.and_then(|(_, ck)| ck.observers.get(NAME)) {
            Some(v) => serde_json::from_value(v.clone()).map_err(|e| {
                Error::Invalid(format!(
                    "checkpoint at step {}: tangle spacings unreadable ({e}); start the member again (remove its partial directory)",
                    run.sys.step
                ))
            })?,
            None => Vec::new(),
        };
        Ok(())
    }
    fn frame(&mut self, f: &FrameView) -> Result<Flow> {
        let step = f.sys.step;
        // A frame on the checkpoint's step may be seen again after a resume.
        self.rows.retain(|r| r.step < step);
        let ts = tangle_spacing(f.tangle)?;
        if let Some(l) = head_spacing(&ts, f.sys) {
            self.rows.push(SpacingRow {
                step,
                time: step as f64 * f.params.dt,
                spacing: l,
            });
        }
        Ok(Flow::Continue)
    }
    fn state(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.rows).ok()
    }
    fn outputs(&self, _: &RunStatus) -> Vec<String> {
        vec!["spacing.csv".into()]
    }
    fn finish(&mut self, end: &RunEnd) -> Result<()> {
        let mut text = String::from("step,time,spacing\n");
        for r in &self.rows {
            text.push_str(&format!("{},{},{}\n", r.step, r.time, r.spacing));
        }
        crate::io::write_bytes_atomic(&end.out.join("spacing.csv"), text.as_bytes())
    }
}

/// Read a member's `spacing.csv`.
pub(crate) fn read_spacing(path: &std::path::Path) -> Result<Vec<SpacingRow>> {
    let fix = "rerun the member (remove its directory)";
    let mut r = csv::Reader::from_path(path)
        .map_err(|e| Error::bad_input(path, "file", e.to_string(), fix))?;
    let mut rows = Vec::new();
    for (i, rec) in r.deserialize::<SpacingRow>().enumerate() {
        let row =
            rec.map_err(|e| Error::bad_input(path, format!("row {}", i + 2), e.to_string(), fix))?;
        if !row.spacing.is_finite() || !row.time.is_finite() {
            return Err(Error::bad_input(
                path,
                format!("row {}", i + 2),
                "not a finite number",
                fix,
            ));
        }
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_mean_keeps_the_frames_from_50_to_100_over_alpha() {
        let rows: Vec<SpacingRow> = (0..=20)
            .map(|k| SpacingRow {
                step: k,
                time: 0.25 * k as f64,
                spacing: k as f64,
            })
            .collect();
        // alpha = 20: window [2.5, 5], frames 10..=20 -> mean 15 over 11 frames.
        assert_eq!(window(20.0), (2.5, 5.0));
        assert_eq!(window_mean(&rows, window(20.0)), (Some(15.0), 11));
        // alpha = 10: window [5, 10] holds only the last frame (t = 5).
        assert_eq!(window_mean(&rows, window(10.0)), (Some(20.0), 1));
        assert_eq!(window_mean(&rows, window(5.0)), (None, 0));
    }
}

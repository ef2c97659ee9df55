//! Merging a complete ensemble into `ensemble.csv`, `ensemble.json` and its figures.

use super::heads::read_run_gait;
use super::plan::{member_dir, read_plan_json};
use super::spacing::{read_spacing, window, window_mean, SpacingRow};
use super::{ENSEMBLE_FORMAT, TANGLED_TC};
use crate::error::{Error, Result};
use crate::sim::run::{self, ContactRow};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// One member's row of the merged ensemble.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemberResult {
    pub index: usize,
    pub id: String,
    pub values: BTreeMap<String, serde_json::Value>,
    /// `finished` or `diverged`.
    pub status: String,
    /// Steps run (to the last good state, for a diverged member).
    pub steps: u64,
    pub worms: usize,
    /// Contact radius h_eff of the T_c values.
    pub contact_radius: f64,
    pub final_total_contact_link_per_worm: f64,
    pub final_mean_degree: f64,
    pub peak_total_contact_link_per_worm: f64,
    pub peak_step: u64,
    /// Final T_c > 2.
    pub tangled: bool,
    /// T_c of the last frame and the largest, of the smoothed T_c(t)
    /// ([`smooth_contact_link`]).
    pub final_smoothed_total_contact_link_per_worm: f64,
    pub peak_smoothed_total_contact_link_per_worm: f64,
    /// Gait measured on the simulated head tracks (medians over worms of the
    /// likelihood estimator, `gait.json`); absent when no track could be fitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_lambda: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_speed: Option<f64>,
    /// gamma = alpha / (2 pi lambda) of the measured alpha and lambda above
    /// ([`crate::numbers::chirality_number`]); absent unless both are positive.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_gamma: Option<f64>,
    pub worms_fitted: usize,
    /// The driven turning rate (the member's `alpha` parameter), which sets the
    /// window of the tangle spacing.
    pub driven_alpha: f64,
    /// [50/alpha, 100/alpha] in the run's time units (SI, Fig. S6B).
    pub spacing_window: [f64; 2],
    /// Tangle spacing l averaged over the saved frames in `spacing_window`
    /// ([`super::spacing`]); absent when the run saved no frame there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing: Option<f64>,
    /// Saved frames averaged into `spacing`.
    pub spacing_frames: usize,
    /// Loop number R = v / (alpha l) of the measured v and alpha and of `spacing`
    /// ([`crate::numbers::loop_number`]), all in the run's length and time units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_loop_number: Option<f64>,
    /// T_c(t): every saved frame.
    pub contact_link: Vec<ContactRow>,
    /// T_c(t) smoothed, one value per row of `contact_link`.
    pub contact_link_smoothed: Vec<f64>,
    /// l(t): every saved frame (SI Fig. S6B).
    pub spacing_series: Vec<SpacingRow>,
}

/// Points of the moving average of [`smooth_contact_link`].
pub const SMOOTH_SPAN: usize = 5;

/// T_c(t) smoothed for plotting and for the smoothed final and peak values. The SI
/// smooths its T_c(t) plots (Fig. 3F, 4E: "since T_c depends on the sharp contact
/// threshold ... we smooth our plots of T_c against time") without saying how. The
/// authors worked in MATLAB; this is its `movmean(y, 5)`: a centred moving average
/// over [`SMOOTH_SPAN`] = 5 saved frames, the window cut short at the ends (the last
/// value averages the last 3), so the smoothed final T_c is a smoothed value too,
/// which MATLAB's `smooth`, keeping both end points raw, would not give. The raw T_c(t)
/// stays alongside, and `tangled` uses the raw final T_c.
pub fn smooth_contact_link(values: &[f64]) -> Vec<f64> {
    let n = values.len();
    let half = SMOOTH_SPAN / 2;
    (0..n)
        .map(|i| {
            let w = &values[i.saturating_sub(half)..(i + half + 1).min(n)];
            w.iter().sum::<f64>() / w.len() as f64
        })
        .collect()
}

fn positive(v: f64) -> Option<f64> {
    (v.is_finite() && v > 0.0).then_some(v)
}

/// `ensemble.json`: every member's outcome, written by the `ensemble run` that
/// finishes the last member or by `ensemble merge`; read back with [`read_report`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnsembleReport {
    pub format: String,
    pub keys: Vec<String>,
    pub tangled_threshold: f64,
    pub n_members: usize,
    pub n_tangled: usize,
    pub n_diverged: usize,
    pub members: Vec<MemberResult>,
}

impl crate::io::report::Report for EnsembleReport {
    const SCHEMA: &'static str = "tanglekit.ensemble";
    const VERSION: u64 = 2;
    const WRITTEN_BY: &'static str = "tanglekit ensemble merge";
}

/// Read an `ensemble.json`, checking its schema and version.
pub fn read_report(path: &Path) -> Result<EnsembleReport> {
    crate::io::report::read_report(path)
}

fn read_rows(path: &Path) -> Result<Vec<ContactRow>> {
    let mut r = csv::Reader::from_path(path).map_err(|e| {
        Error::bad_input(
            path,
            "file",
            e.to_string(),
            "rerun the member (remove its directory)",
        )
    })?;
    let mut rows = Vec::new();
    for (i, rec) in r.deserialize::<ContactRow>().enumerate() {
        rows.push(rec.map_err(|e| {
            Error::bad_input(
                path,
                format!("row {}", i + 2),
                e.to_string(),
                "rerun the member (remove its directory)",
            )
        })?);
    }
    Ok(rows)
}

fn value_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Merge the members in `dir` into `ensemble.csv`, `ensemble.json` and
/// `ensemble_tc.png`. Errors, naming them, when members are missing.
pub fn merge(dir: &Path) -> Result<EnsembleReport> {
    let plan = read_plan_json(&dir.join("plan.json"))?;
    let missing: Vec<&str> = plan
        .members
        .iter()
        .filter(|m| !member_dir(dir, m).join("summary.json").is_file())
        .map(|m| m.id.as_str())
        .collect();
    if !missing.is_empty() {
        let shown: Vec<&str> = missing.iter().copied().take(5).collect();
        return Err(Error::bad_input(
            dir.join("members"),
            "members",
            format!(
                "{} of {} members not finished ({}{})",
                missing.len(),
                plan.members.len(),
                shown.join(", "),
                if missing.len() > 5 { ", ..." } else { "" }
            ),
            format!(
                "run `tanglekit ensemble run {} --out {}` (every shard) first",
                plan.source.display(),
                dir.display()
            ),
        ));
    }
    let mut members = Vec::new();
    for m in &plan.members {
        let d = member_dir(dir, m);
        let rerun = |e: Error| e.with_fix("rerun the member (remove its directory)");
        let s = run::read_summary(&d.join("summary.json")).map_err(rerun)?;
        let rows = read_rows(&d.join("contact_link.csv"))?;
        let g = read_run_gait(&d.join("gait.json")).map_err(rerun)?;
        let spacing_series = read_spacing(&d.join("spacing.csv"))?;
        let driven_alpha = s.parameters.alpha;
        let win = window(driven_alpha);
        let (spacing, spacing_frames) = window_mean(&spacing_series, win);
        let raw: Vec<f64> = rows.iter().map(|r| r.total_contact_link_per_worm).collect();
        let smoothed = smooth_contact_link(&raw);
        let measured_gamma = match (g.median_alpha, g.median_lambda) {
            (Some(a), Some(l)) if a > 0.0 && l > 0.0 => {
                positive(crate::numbers::chirality_number(a, l))
            }
            _ => None,
        };
        let measured_loop_number = match (g.median_speed, g.median_alpha, spacing) {
            (Some(v), Some(a), Some(l)) if a > 0.0 && l > 0.0 => {
                positive(crate::numbers::loop_number(v, a, l))
            }
            _ => None,
        };
        let (peak, peak_step) = rows.iter().fold((f64::NEG_INFINITY, 0), |acc, r| {
            if r.total_contact_link_per_worm > acc.0 {
                (r.total_contact_link_per_worm, r.step)
            } else {
                acc
            }
        });
        members.push(MemberResult {
            index: m.index,
            id: m.id.clone(),
            values: m.values.clone(),
            status: s.status,
            steps: s.steps,
            worms: s.worms,
            contact_radius: s.contact_radius,
            final_total_contact_link_per_worm: s.final_total_contact_link_per_worm,
            final_mean_degree: s.final_mean_degree,
            peak_total_contact_link_per_worm: if peak.is_finite() { peak } else { 0.0 },
            peak_step,
            tangled: s.final_total_contact_link_per_worm > TANGLED_TC,
            final_smoothed_total_contact_link_per_worm: smoothed.last().copied().unwrap_or(0.0),
            peak_smoothed_total_contact_link_per_worm: smoothed.iter().copied().fold(0.0, f64::max),
            measured_alpha: g.median_alpha,
            measured_lambda: g.median_lambda,
            measured_speed: g.median_speed,
            measured_gamma,
            worms_fitted: g.worms_fitted,
            driven_alpha,
            spacing_window: [win.0, win.1],
            spacing,
            spacing_frames,
            measured_loop_number,
            contact_link: rows,
            contact_link_smoothed: smoothed,
            spacing_series,
        });
    }
    let report = EnsembleReport {
        format: ENSEMBLE_FORMAT.into(),
        keys: plan.keys.clone(),
        tangled_threshold: TANGLED_TC,
        n_members: members.len(),
        n_tangled: members.iter().filter(|m| m.tangled).count(),
        n_diverged: members.iter().filter(|m| m.status == "diverged").count(),
        members,
    };
    write_csv(&dir.join("ensemble.csv"), &report)?;
    crate::io::report::write_report(&dir.join("ensemble.json"), &report)?;
    // The figures, and the phase diagram computed only to draw the members on it.
    #[cfg(feature = "plot")]
    {
        crate::plot::ensemble::contact_link_by_group(&dir.join("ensemble_tc.png"), &report)?;
        let diagram = phase_diagram_for(&report)?;
        crate::plot::ensemble::members_on_phase_diagram(
            &dir.join("ensemble_phase.png"),
            &diagram,
            &report,
        )?;
    }
    Ok(report)
}

fn write_csv(path: &Path, rep: &EnsembleReport) -> Result<()> {
    let mut header: Vec<String> = vec!["index".into(), "id".into()];
    header.extend(rep.keys.iter().cloned());
    for h in [
        "status",
        "steps",
        "worms",
        "contact_radius",
        "final_total_contact_link_per_worm",
        "final_mean_degree",
        "peak_total_contact_link_per_worm",
        "peak_step",
        "tangled",
        "measured_alpha",
        "measured_lambda",
        "measured_speed",
        "measured_gamma",
        "worms_fitted",
        "driven_alpha",
        "spacing_window_start",
        "spacing_window_end",
        "spacing",
        "spacing_frames",
        "measured_loop_number",
        "final_smoothed_total_contact_link_per_worm",
        "peak_smoothed_total_contact_link_per_worm",
    ] {
        header.push(h.into());
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    let io = |e: csv::Error| Error::Invalid(format!("{}: {e}", path.display()));
    w.write_record(&header).map_err(io)?;
    for m in &rep.members {
        let mut rec: Vec<String> = vec![m.index.to_string(), m.id.clone()];
        for k in &rep.keys {
            rec.push(m.values.get(k).map(value_text).unwrap_or_default());
        }
        rec.extend([
            m.status.clone(),
            m.steps.to_string(),
            m.worms.to_string(),
            format!("{}", m.contact_radius),
            format!("{}", m.final_total_contact_link_per_worm),
            format!("{}", m.final_mean_degree),
            format!("{}", m.peak_total_contact_link_per_worm),
            m.peak_step.to_string(),
            m.tangled.to_string(),
        ]);
        for v in [
            m.measured_alpha,
            m.measured_lambda,
            m.measured_speed,
            m.measured_gamma,
        ] {
            rec.push(v.map(|v| format!("{v}")).unwrap_or_default());
        }
        rec.push(m.worms_fitted.to_string());
        rec.push(format!("{}", m.driven_alpha));
        rec.push(format!("{}", m.spacing_window[0]));
        rec.push(format!("{}", m.spacing_window[1]));
        rec.push(m.spacing.map(|v| format!("{v}")).unwrap_or_default());
        rec.push(m.spacing_frames.to_string());
        rec.push(
            m.measured_loop_number
                .map(|v| format!("{v}"))
                .unwrap_or_default(),
        );
        rec.push(format!("{}", m.final_smoothed_total_contact_link_per_worm));
        rec.push(format!("{}", m.peak_smoothed_total_contact_link_per_worm));
        w.write_record(&rec).map_err(io)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
    crate::io::write_bytes_atomic(path, &bytes)
}

impl MemberResult {
    /// Where the member sits on the phase diagram, (measured gamma, measured R), when
    /// both are known.
    pub fn phase_point(&self) -> Option<(f64, f64)> {
        Some((self.measured_gamma?, self.measured_loop_number?))
    }

    /// The member's varied values other than the seed, as `key=value, ...`: members
    /// that differ only in their seed are replicates of one condition.
    pub fn group_label(&self) -> String {
        let parts: Vec<String> = self
            .values
            .iter()
            .filter(|(k, _)| k.as_str() != "seed")
            .map(|(k, v)| format!("{k}={}", value_text(v)))
            .collect();
        if parts.is_empty() {
            "all members".into()
        } else {
            parts.join(", ")
        }
    }
}

/// Samples a cell of the merged phase diagram: T to about +-0.1 (its stderr at 400
/// samples is under 0.15, BENCHMARKS.md), enough to draw the T* = 2 contour under the
/// members, in about a CPU-second. `phase-diagram` draws finer ones.
pub const PHASE_SAMPLES: usize = 100;
/// Cells of the merged phase diagram along each axis.
pub const PHASE_CELLS: usize = 21;

/// The mean-field diagram the members are drawn on: the paper's Fig. 4C settings
/// (D_R / alpha = 0.4, r / l = 1/3, L / l = 25, square lattice, seed 1) over
/// `phase-diagram`'s default ranges (gamma 0.05 to 5, R 0.2 to 10, log axes), widened
/// to hold every placed member, to gamma 0.01 to 100 and R 0.1 to 100 at most (a
/// cell's cost grows as 1 / R, the run lasting (L / l) / R turns; members beyond are
/// counted in the figure's title, not drawn).
pub fn phase_diagram_for(rep: &EnsembleReport) -> Result<crate::meanfield::phase::PhaseDiagram> {
    use crate::meanfield::phase::{compute, Axis};
    let placed: Vec<(f64, f64)> = rep.members.iter().filter_map(|m| m.phase_point()).collect();
    let span = |lo: f64, hi: f64, min: f64, max: f64, vals: &mut dyn Iterator<Item = f64>| {
        let (mut a, mut b) = (lo, hi);
        for v in vals {
            a = a.min(v / 1.3);
            b = b.max(v * 1.3);
        }
        (a.max(min), b.min(max))
    };
    let (g0, g1) = span(0.05, 5.0, 0.01, 100.0, &mut placed.iter().map(|p| p.0));
    let (r0, r1) = span(0.2, 10.0, 0.1, 100.0, &mut placed.iter().map(|p| p.1));
    let axis = |start, stop| Axis {
        start,
        stop,
        count: PHASE_CELLS,
        log: true,
    };
    compute(
        axis(g0, g1),
        axis(r0, r1),
        &crate::meanfield::Settings::paper(1.0, 1.0),
        &crate::meanfield::Obstacles::Lattice(crate::meanfield::Lattice::Square),
        PHASE_SAMPLES,
        1,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_keeps_a_straight_line_inside_and_averages_the_ends_over_three() {
        let ramp: Vec<f64> = (0..8).map(|k| 2.0 * k as f64).collect();
        let s = smooth_contact_link(&ramp);
        // Interior points of a line are their own 5-point mean; the end points average
        // 3 values (0, 2, 4 -> 2) and their neighbours 4 (0, 2, 4, 6 -> 3).
        assert_eq!(&s[2..6], &ramp[2..6]);
        assert_eq!((s[0], s[1]), (2.0, 3.0));
        assert_eq!((s[7], s[6]), (12.0, 11.0));
        assert_eq!(smooth_contact_link(&[1.0]), [1.0]);
        assert!(smooth_contact_link(&[]).is_empty());
        // A spike of 5 spreads to 1 over the five frames around it.
        let spike = [0.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(
            smooth_contact_link(&spike),
            [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0]
        );
    }
}

//! The files of `phase-diagram` (`phase.csv`, `phase.json` and, with the `plot`
//! feature, `phase.png` and `trajectories.png`), and the one input that joins two
//! stages: the gait overlay read from a fit-gait report ([`read_gait_overlays`]). That
//! reader is here rather than in [`crate::meanfield`] so that the mean-field model
//! does not depend on the gait fitting; the diagram, its report
//! ([`PhaseReport`]) and the point overlays stay there.

use crate::error::Result;
use crate::meanfield::obstacles::Obstacles;
use crate::meanfield::phase::{Overlay, PhaseDiagram, PhaseReport, TrajectoryPanel};
use crate::meanfield::tangling::Trajectory;
use std::path::Path;

/// The sample paths of `trajectories.png`: one per panel, on `obstacles`; `omitted`
/// overlay points got no panel.
pub struct TrajectoryFigure<'a> {
    pub panels: &'a [TrajectoryPanel],
    pub trajectories: &'a [Trajectory],
    pub obstacles: &'a Obstacles,
    pub omitted: usize,
}

/// Write `phase.csv`, `phase.png` (titled `title`, with `overlays`), with `figure`
/// `trajectories.png`, and `phase.json` (`report`) into `dir` (created if needed).
pub fn write_outputs(
    dir: &Path,
    d: &PhaseDiagram,
    overlays: &[Overlay],
    title: &str,
    figure: Option<&TrajectoryFigure>,
    report: &PhaseReport,
) -> Result<()> {
    crate::io::ensure_dir(dir)?;
    d.write_csv(&dir.join("phase.csv"))?;
    #[cfg(feature = "plot")]
    {
        crate::plot::phase::diagram(&dir.join("phase.png"), d, overlays, title)?;
        if let Some(f) = figure {
            crate::plot::phase::trajectories(
                &dir.join("trajectories.png"),
                f.panels,
                f.trajectories,
                f.obstacles,
                f.omitted,
            )?;
        }
    }
    #[cfg(not(feature = "plot"))]
    let _ = (overlays, title, figure);
    crate::io::report::write_report(&dir.join("phase.json"), report)
}

/// Above this many fitted tracks the gait overlay draws each track small and
/// unlabelled, plus one labelled marker at the median gait: two hundred labels would
/// hide the diagram.
pub const MAX_LABELLED_GAITS: usize = 12;

/// Gait points from a fit-gait result ([`crate::gait::report::GaitReport`]): each
/// track's likelihood (gamma, R) when it has both (positive), else its paper (gamma,
/// R) ([`TrackReport::gamma_and_loop_number`]); tracks with neither are skipped. Each
/// point is labelled `track ID` by its `track_id` (as in gait.json and gait.csv).
/// Returns the overlays and the number of tracks skipped. With more than
/// [`MAX_LABELLED_GAITS`] tracks, the tracks are small and a last overlay holds the
/// median gamma and median R over them. Pooled group fits (`groups`, from `fit-gait
/// --group-by`) with a positive (gamma, R) follow, labelled `NAME (pooled, N tracks)`.
///
/// [`TrackReport::gamma_and_loop_number`]: crate::gait::report::TrackReport::gamma_and_loop_number
pub fn read_gait_overlays(path: &Path) -> Result<(Vec<Overlay>, usize)> {
    let report = crate::gait::report::read_gait_report(path)?;
    let mut out = Vec::new();
    let mut skipped = 0;
    for t in &report.tracks {
        let Some((gamma, loop_number)) = t.gamma_and_loop_number() else {
            skipped += 1;
            continue;
        };
        out.push(Overlay {
            label: format!("track {}", t.track_id),
            gamma,
            loop_number,
            outcome: None,
            gait: true,
            small: false,
        });
    }
    if out.len() > MAX_LABELLED_GAITS {
        let median = |f: &dyn Fn(&Overlay) -> f64| {
            let v: Vec<f64> = out.iter().map(f).collect();
            crate::gait::median(&v).unwrap_or(f64::NAN)
        };
        let (gamma, loop_number) = (median(&|o| o.gamma), median(&|o| o.loop_number));
        let n = out.len();
        for o in &mut out {
            o.small = true;
        }
        out.push(Overlay {
            label: format!("median of {n} tracks"),
            gamma,
            loop_number,
            outcome: None,
            gait: true,
            small: false,
        });
    }
    // Pooled group fits: always labelled, after the tracks.
    for g in &report.groups {
        if let Some((gamma, loop_number)) = g.gamma_and_loop_number() {
            out.push(Overlay {
                label: format!("{} (pooled, {} tracks)", g.group, g.n_tracks),
                gamma,
                loop_number,
                outcome: None,
                gait: true,
                small: false,
            });
        }
    }
    Ok((out, skipped))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meanfield::phase::read_point_overlays;

    /// (gamma, R) of a track's likelihood fit and of its paper recipe.
    type Fits = (Option<(f64, f64)>, Option<(f64, f64)>);

    /// A gait.json of tracks with the given fits, written by the real writer: the
    /// report of no fits, then typed tracks.
    fn gait_file(path: &Path, tracks: &[Fits]) {
        use crate::gait::report::{
            EstimateReport, GaitReport, LikelihoodTrackReport, PaperTrackReport, TrackReport,
        };
        let set = crate::gait::tracks::TrackSet {
            source: "tracks.csv".into(),
            dt: 0.1,
            dt_inferred: false,
            tracks: Vec::new(),
            warnings: Vec::new(),
        };
        let mut r = GaitReport::new(&set, &[], &Default::default());
        let est = |g: Option<(f64, f64)>| EstimateReport {
            gamma: g.map(|g| g.0),
            loop_number: g.map(|g| g.1),
            ..Default::default()
        };
        r.tracks = tracks
            .iter()
            .enumerate()
            .map(|(k, &(l, p))| TrackReport {
                track_id: 10 + k as i64,
                n_spots: 100,
                duration: 10.0,
                fitted: l.is_some() || p.is_some(),
                paper: p.map(|p| PaperTrackReport {
                    estimate: est(Some(p)),
                    alpha_mean_abs: None,
                    n_sign_changes: 3,
                    cutoff: Some(1.5),
                }),
                likelihood: l.map(|l| LikelihoodTrackReport {
                    estimate: est(Some(l)),
                    ..Default::default()
                }),
                warnings: Vec::new(),
                verdict: None,
                paper_verdict: None,
                stalls: Vec::new(),
                group: None,
                file: None,
            })
            .collect();
        crate::io::report::write_report(path, &r).unwrap();
    }

    #[test]
    fn overlay_files_are_read_and_bad_ones_explained() {
        let dir = std::env::temp_dir().join(format!("tk-phase-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let g = dir.join("gait.json");
        gait_file(
            &g,
            &[
                (Some((0.7, 1.2)), Some((9.0, 9.0))),
                (None, Some((0.3, 2.0))),
                // A likelihood R that is not positive falls back to the paper's.
                (Some((0.5, -1.0)), Some((0.4, 3.0))),
                (None, None),
            ],
        );
        let (o, skipped) = read_gait_overlays(&g).unwrap();
        assert_eq!(skipped, 1);
        assert_eq!(o.len(), 3);
        assert_eq!((o[0].gamma, o[0].loop_number), (0.7, 1.2));
        assert_eq!((o[1].label.as_str(), o[1].gamma), ("track 11", 0.3));
        assert_eq!((o[2].gamma, o[2].loop_number), (0.4, 3.0));
        assert!(
            o.iter().all(|o| !o.small),
            "few tracks are labelled one by one"
        );
        // Many tracks: drawn small, summarised by their median gait.
        let many: Vec<_> = (0..15)
            .map(|k| (Some((0.1 * (k + 1) as f64, 10.0 - k as f64 * 0.5)), None))
            .collect();
        gait_file(&g, &many);
        let (o, _) = read_gait_overlays(&g).unwrap();
        assert_eq!(o.len(), 16);
        assert!(o[..15].iter().all(|o| o.small));
        let m = &o[15];
        assert_eq!(m.label, "median of 15 tracks");
        assert!(!m.small);
        assert!((m.gamma - 0.8).abs() < 1e-12 && (m.loop_number - 6.5).abs() < 1e-12);
        // Not a gait report, or one without its header: refused, saying which.
        std::fs::write(&g, r#"{"nothing": 1}"#).unwrap();
        let e = read_gait_overlays(&g).unwrap_err().to_string();
        assert!(
            e.contains("gait.json") && e.contains("no \"schema\""),
            "{e}"
        );
        std::fs::write(
            &g,
            r#"{"schema": "tanglekit.run_gait", "version": 1, "tracks": []}"#,
        )
        .unwrap();
        let e = read_gait_overlays(&g).unwrap_err().to_string();
        assert!(e.contains("'tanglekit.run_gait' report"), "{e}");
        std::fs::write(&g, r#"{"schema": "tanglekit.gait", "version": 1}"#).unwrap();
        let e = read_gait_overlays(&g).unwrap_err().to_string();
        assert!(e.contains("missing field"), "{e}");
        let p = dir.join("points.csv");
        std::fs::write(
            &p,
            "label,gamma,loop_number,outcome\nA,1.9,2.6,tangled\nB,0.2,1.1\n",
        )
        .unwrap();
        let pts = read_point_overlays(&p).unwrap();
        assert_eq!(pts.len(), 2);
        assert_eq!(pts[0].outcome.as_deref(), Some("tangled"));
        assert_eq!(pts[1].outcome, None);
        std::fs::write(&p, "A,1.9,-2\n").unwrap();
        let err = read_point_overlays(&p).unwrap_err().to_string();
        assert!(
            err.contains("line 1") && err.contains("loop_number"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

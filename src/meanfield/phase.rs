//! The tangling phase diagram T(gamma, R) (main text Fig. 4C; supplement Figs. S4, S5).
//!
//! Cells of a (gamma, R) grid are independent Monte Carlo estimates, computed in
//! parallel with rayon; cell k (row-major, R slowest) draws every trajectory from
//! `rng_for(seed, k)`, so a diagram is the same on any number of threads and any
//! cell can be recomputed alone. The figure is a heat map coloured blue below and red
//! above the critical index T* = 2 with the T* contour traced by marching squares
//! over the cell centres (in log coordinates on log axes), optional overlays of
//! measured gaits and labelled points, and a second figure of sample trajectories with
//! obstacles coloured by their contact winding (Fig. S5D-F).

use super::obstacles::Obstacles;
use super::tangling::{tangling_index, trajectory, Estimate, Settings, Workspace};
use crate::error::{Error, Result};
use std::path::Path;

/// The critical tangling index separating tangling from untangling gaits.
pub const T_STAR: f64 = 2.0;

/// One axis of the grid: `count` values from `start` to `stop`, geometric when `log`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Axis {
    pub start: f64,
    pub stop: f64,
    pub count: usize,
    pub log: bool,
}

impl Axis {
    /// Parse `START:STOP:COUNT`; `what` names the option in errors.
    pub fn parse(text: &str, log: bool, what: &str) -> Result<Axis> {
        let bad = |problem: String| {
            Error::Invalid(format!(
                "{what} '{text}': {problem}; write START:STOP:COUNT, e.g. 0.1:10:41"
            ))
        };
        let parts: Vec<&str> = text.split(':').collect();
        if parts.len() != 3 {
            return Err(bad("expected three fields separated by ':'".into()));
        }
        let num = |s: &str| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| bad(format!("'{s}' is not a number")))
        };
        let (start, stop) = (num(parts[0])?, num(parts[1])?);
        let count: usize = parts[2]
            .trim()
            .parse()
            .map_err(|_| bad(format!("'{}' is not a whole number", parts[2])))?;
        if !(start.is_finite() && stop.is_finite() && start > 0.0 && stop > 0.0) {
            return Err(bad("START and STOP must be positive numbers".into()));
        }
        if count == 0 || count > 10_000 {
            return Err(bad("COUNT must be between 1 and 10000".into()));
        }
        if count > 1 && start >= stop {
            return Err(bad("START must be below STOP".into()));
        }
        Ok(Axis {
            start,
            stop,
            count,
            log,
        })
    }

    pub(crate) fn values(&self) -> Vec<f64> {
        if self.count == 1 {
            return vec![self.start];
        }
        let n = (self.count - 1) as f64;
        (0..self.count)
            .map(|i| {
                let s = i as f64 / n;
                if self.log {
                    (self.start.ln() + s * (self.stop.ln() - self.start.ln())).exp()
                } else {
                    self.start + s * (self.stop - self.start)
                }
            })
            .collect()
    }

    /// Coordinate in which the grid is uniform (ln on log axes).
    fn coord(&self, v: f64) -> f64 {
        if self.log {
            v.ln()
        } else {
            v
        }
    }

    fn uncoord(&self, c: f64) -> f64 {
        if self.log {
            c.exp()
        } else {
            c
        }
    }

    /// Cell edges: midpoints between values (in the uniform coordinate), half a cell
    /// beyond the ends.
    pub fn edges(&self) -> Vec<f64> {
        let v: Vec<f64> = self.values().iter().map(|&x| self.coord(x)).collect();
        let h = if v.len() > 1 {
            v[1] - v[0]
        } else if self.log {
            0.2
        } else {
            0.1 * v[0].abs().max(1e-3)
        };
        let mut e = vec![v[0] - 0.5 * h];
        e.extend(v.windows(2).map(|w| 0.5 * (w[0] + w[1])));
        e.push(v[v.len() - 1] + 0.5 * h);
        e.into_iter().map(|c| self.uncoord(c)).collect()
    }
}

/// A computed diagram: `cells[j * gamma.len() + i]` is T at (`gamma[i]`, `loop_number[j]`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct PhaseDiagram {
    pub gamma_axis: Axis,
    pub loop_axis: Axis,
    pub gamma: Vec<f64>,
    pub loop_number: Vec<f64>,
    pub cells: Vec<Estimate>,
}

/// Compute T over the grid with `samples` trajectories a cell; `base` supplies the
/// noise, contact, length and step (its gamma and R are replaced per cell).
pub fn compute(
    gamma_axis: Axis,
    loop_axis: Axis,
    base: &Settings,
    obstacles: &Obstacles,
    samples: usize,
    seed: u64,
) -> Result<PhaseDiagram> {
    use rayon::prelude::*;
    if samples < 2 {
        return Err(Error::Invalid(
            "--samples (samples= in Python) must be at least 2 to give a standard error".into(),
        ));
    }
    let gamma = gamma_axis.values();
    let loop_number = loop_axis.values();
    let ng = gamma.len();
    let n = ng * loop_number.len();
    for &r in [loop_number[0], loop_number[loop_number.len() - 1]].iter() {
        for &g in [gamma[0], gamma[ng - 1]].iter() {
            Settings {
                gamma: g,
                loop_number: r,
                ..*base
            }
            .validate()?;
        }
    }
    let pb = crate::util::progress(n as u64, "phase cells");
    let cells: Vec<Estimate> = (0..n)
        .into_par_iter()
        .map_init(Workspace::default, |ws, k| {
            let s = Settings {
                gamma: gamma[k % ng],
                loop_number: loop_number[k / ng],
                ..*base
            };
            let mut rng = crate::util::rng_for(seed, k as u64);
            let e = tangling_index(&s, obstacles, samples, &mut rng, ws);
            pb.inc(1);
            e
        })
        .collect();
    pb.finish_and_clear();
    Ok(PhaseDiagram {
        gamma_axis,
        loop_axis,
        gamma,
        loop_number,
        cells,
    })
}

/// The largest |T_a - T_b| over two diagrams on the same grid.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Difference {
    pub max_abs: f64,
    pub gamma: f64,
    pub loop_number: f64,
    /// Combined standard error of the difference at that cell.
    pub stderr: f64,
    /// Mean |T_a - T_b| over all cells.
    pub mean_abs: f64,
    /// Cells on opposite sides of T* in the two diagrams.
    pub side_changes: usize,
}

impl PhaseDiagram {
    pub fn at(&self, i_gamma: usize, j_loop: usize) -> Estimate {
        self.cells[j_loop * self.gamma.len() + i_gamma]
    }

    /// Compare with another diagram on the same grid.
    pub fn difference(&self, other: &PhaseDiagram) -> Result<Difference> {
        if self.gamma != other.gamma || self.loop_number != other.loop_number {
            return Err(Error::Invalid("diagrams are on different grids".into()));
        }
        let mut best = Difference {
            max_abs: -1.0,
            gamma: 0.0,
            loop_number: 0.0,
            stderr: 0.0,
            mean_abs: 0.0,
            side_changes: 0,
        };
        let mut sum = 0.0;
        for (k, (a, b)) in self.cells.iter().zip(&other.cells).enumerate() {
            let d = (a.mean - b.mean).abs();
            sum += d;
            if (a.mean > T_STAR) != (b.mean > T_STAR) {
                best.side_changes += 1;
            }
            if d > best.max_abs {
                best.max_abs = d;
                best.gamma = self.gamma[k % self.gamma.len()];
                best.loop_number = self.loop_number[k / self.gamma.len()];
                best.stderr = (a.stderr.powi(2) + b.stderr.powi(2)).sqrt();
            }
        }
        best.mean_abs = sum / self.cells.len() as f64;
        Ok(best)
    }

    /// `gamma,loop_number,tangling_index,stderr`, one row a cell, R slowest.
    pub(crate) fn write_csv(&self, path: &Path) -> Result<()> {
        if let Some(c) = self
            .cells
            .iter()
            .find(|c| !(c.mean.is_finite() && c.stderr.is_finite()))
        {
            return Err(Error::Numerical(format!(
                "refusing to write {}: a cell has T = {} +- {}",
                path.display(),
                c.mean,
                c.stderr
            )));
        }
        crate::io::write_atomic(path, |w| {
            writeln!(w, "gamma,loop_number,tangling_index,stderr")?;
            for (k, c) in self.cells.iter().enumerate() {
                let g = self.gamma[k % self.gamma.len()];
                let r = self.loop_number[k / self.gamma.len()];
                writeln!(w, "{g},{r},{},{}", c.mean, c.stderr)?;
            }
            Ok(())
        })
    }

    /// The diagram with every cell's T replaced by its 3 x 3 binomial average (weights
    /// 1-2-1 by 1-2-1, renormalised at the edges): the T* contour of the figure is
    /// traced on it, so that the Monte Carlo noise of single cells (standard error
    /// about 0.1 at 400 samples) does not draw islands of T > 2 along the boundary.
    /// Standard errors are left as they are.
    pub fn smoothed(&self) -> PhaseDiagram {
        let (ng, nr) = (self.gamma.len(), self.loop_number.len());
        let w = [1.0, 2.0, 1.0];
        let mut cells = self.cells.clone();
        for j in 0..nr {
            for i in 0..ng {
                let (mut sum, mut norm) = (0.0, 0.0);
                for (dj, wj) in w.iter().enumerate() {
                    for (di, wi) in w.iter().enumerate() {
                        let (ii, jj) = (i as i64 + di as i64 - 1, j as i64 + dj as i64 - 1);
                        if ii < 0 || jj < 0 || ii >= ng as i64 || jj >= nr as i64 {
                            continue;
                        }
                        let c = self.cells[jj as usize * ng + ii as usize].mean;
                        sum += wi * wj * c;
                        norm += wi * wj;
                    }
                }
                cells[j * ng + i].mean = sum / norm;
            }
        }
        PhaseDiagram {
            cells,
            ..self.clone()
        }
    }

    /// Segments of the level-`level` contour (marching squares over cell centres,
    /// linear interpolation in the axes' uniform coordinates), in (gamma, R).
    pub fn contour(&self, level: f64) -> Vec<[(f64, f64); 2]> {
        let (ng, nr) = (self.gamma.len(), self.loop_number.len());
        let gx: Vec<f64> = self
            .gamma
            .iter()
            .map(|&g| self.gamma_axis.coord(g))
            .collect();
        let ry: Vec<f64> = self
            .loop_number
            .iter()
            .map(|&r| self.loop_axis.coord(r))
            .collect();
        let v = |i: usize, j: usize| self.cells[j * ng + i].mean - level;
        let mut out = Vec::new();
        for j in 0..nr.saturating_sub(1) {
            for i in 0..ng.saturating_sub(1) {
                let corners = [
                    (gx[i], ry[j], v(i, j)),
                    (gx[i + 1], ry[j], v(i + 1, j)),
                    (gx[i + 1], ry[j + 1], v(i + 1, j + 1)),
                    (gx[i], ry[j + 1], v(i, j + 1)),
                ];
                let mut pts = Vec::with_capacity(4);
                for e in 0..4 {
                    let (a, b) = (corners[e], corners[(e + 1) % 4]);
                    if (a.2 >= 0.0) != (b.2 >= 0.0) {
                        let s = a.2 / (a.2 - b.2);
                        pts.push((a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1)));
                    }
                }
                let to_data =
                    |p: (f64, f64)| (self.gamma_axis.uncoord(p.0), self.loop_axis.uncoord(p.1));
                match pts.len() {
                    2 => out.push([to_data(pts[0]), to_data(pts[1])]),
                    4 => {
                        // Saddle: pair edges by the sign of the centre value.
                        let centre: f64 = corners.iter().map(|c| c.2).sum::<f64>() / 4.0;
                        if (centre >= 0.0) == (corners[0].2 >= 0.0) {
                            out.push([to_data(pts[0]), to_data(pts[3])]);
                            out.push([to_data(pts[1]), to_data(pts[2])]);
                        } else {
                            out.push([to_data(pts[0]), to_data(pts[1])]);
                            out.push([to_data(pts[2]), to_data(pts[3])]);
                        }
                    }
                    _ => {}
                }
            }
        }
        out
    }
}

/// A labelled point drawn over the diagram.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Overlay {
    pub label: String,
    pub gamma: f64,
    pub loop_number: f64,
    /// "tangled", "untangled", or anything else (drawn neutral); `None` for gaits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome: Option<String>,
    /// True for fitted gaits (drawn as triangles), false for listed points.
    pub gait: bool,
    /// Drawn as a small unlabelled marker: one of many tracks, summarised by a
    /// labelled median overlay (see `crate::output::phase::read_gait_overlays`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub small: bool,
}

/// Labelled points from CSV `label,gamma,loop_number[,outcome]` (header optional,
/// `#` comments and blank lines ignored).
pub fn read_point_overlays(path: &Path) -> Result<Vec<Overlay>> {
    let bytes = crate::io::read_bytes(path)?;
    let text = String::from_utf8_lossy(&bytes);
    let mut out = Vec::new();
    let mut first = true;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(|s| s.trim()).collect();
        let place = format!("line {}", n + 1);
        if first && f.len() >= 3 && f[1].parse::<f64>().is_err() {
            first = false;
            continue; // header
        }
        first = false;
        if f.len() < 3 || f.len() > 4 {
            return Err(Error::bad_input(
                path,
                place,
                format!("{} fields", f.len()),
                "write label,gamma,loop_number[,outcome]",
            ));
        }
        let num = |s: &str, what: &str| -> Result<f64> {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
                _ => Err(Error::bad_input(
                    path,
                    place.clone(),
                    format!("{what} '{s}' is not a positive number"),
                    "write label,gamma,loop_number[,outcome]",
                )),
            }
        };
        out.push(Overlay {
            label: f[0].to_string(),
            gamma: num(f[1], "gamma")?,
            loop_number: num(f[2], "loop_number")?,
            outcome: f.get(3).filter(|s| !s.is_empty()).map(|s| s.to_string()),
            gait: false,
            small: false,
        });
    }
    if out.is_empty() {
        return Err(Error::bad_input(
            path,
            "whole file",
            "no points",
            "write one label,gamma,loop_number[,outcome] row per point",
        ));
    }
    Ok(out)
}

/// How phase.json says cells draw their random numbers (see the module docs).
pub const CELL_STREAMS: &str = "cell k = j * n_gamma + i draws from rng_for(seed, k)";

/// `phase.json`: what a diagram was computed with and a summary of its cells (the
/// cells themselves are in `phase.csv`), the overlays drawn and the trajectory scores.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhaseReport {
    pub settings: PhaseSettings,
    /// Number of cells of the grid.
    pub cells: usize,
    /// Cells whose mean T is above [`T_STAR`].
    pub cells_above_critical: usize,
    pub tangling_index_min: f64,
    pub tangling_index_max: f64,
    /// Largest standard error of a cell's mean.
    pub stderr_max: f64,
    /// Wall time of the grid (s): the one entry that differs between identical runs.
    pub seconds: f64,
    pub overlays: Vec<Overlay>,
    /// Tracks of the `--gaits` file without a usable (gamma, R).
    pub tracks_skipped: usize,
    pub trajectories: Vec<TrajectoryScore>,
    /// The other files of the diagram in the same directory.
    pub files: Vec<String>,
}

impl crate::io::report::Report for PhaseReport {
    const SCHEMA: &'static str = "tanglekit.phase";
    const VERSION: u64 = 1;
    const WRITTEN_BY: &'static str = "tanglekit phase-diagram";
}

/// The settings of a [`PhaseReport`]: grid, model, sampling and obstacles.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhaseSettings {
    pub gamma: Axis,
    pub loop_number: Axis,
    /// D_R / alpha, r / l, L / l and the integration step of [`Settings`].
    pub noise: f64,
    pub contact: f64,
    pub length: f64,
    pub step: f64,
    /// Trajectories per cell.
    pub samples: usize,
    pub seed: u64,
    /// [`T_STAR`].
    pub critical_index: f64,
    /// [`CELL_STREAMS`].
    pub cell_streams: String,
    /// `lattice`, and for a cross-section its file, plane, spacing and size.
    #[serde(flatten)]
    pub obstacles: super::obstacles::ObstacleSource,
}

/// The winding score of one sample trajectory of `trajectories.png`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrajectoryScore {
    pub label: String,
    pub gamma: f64,
    pub loop_number: f64,
    /// Obstacles wound round more than once while in contact.
    pub score: usize,
}

impl PhaseReport {
    /// The report of diagram `d`, computed from `base` (its noise, contact, length and
    /// step) with `samples` trajectories a cell from `seed` among `obstacles`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        d: &PhaseDiagram,
        base: &Settings,
        samples: usize,
        seed: u64,
        obstacles: super::obstacles::ObstacleSource,
        seconds: f64,
        overlays: Vec<Overlay>,
        tracks_skipped: usize,
        trajectories: Vec<TrajectoryScore>,
    ) -> Self {
        let mean = || d.cells.iter().map(|c| c.mean);
        PhaseReport {
            settings: PhaseSettings {
                gamma: d.gamma_axis,
                loop_number: d.loop_axis,
                noise: base.noise,
                contact: base.contact,
                length: base.length,
                step: base.step,
                samples,
                seed,
                critical_index: T_STAR,
                cell_streams: CELL_STREAMS.into(),
                obstacles,
            },
            cells: d.cells.len(),
            cells_above_critical: mean().filter(|&t| t > T_STAR).count(),
            tangling_index_min: mean().fold(f64::INFINITY, f64::min),
            tangling_index_max: mean().fold(f64::NEG_INFINITY, f64::max),
            stderr_max: d.cells.iter().map(|c| c.stderr).fold(0.0, f64::max),
            seconds,
            overlays,
            tracks_skipped,
            trajectories,
            files: vec!["phase.csv".into(), "phase.png".into()],
        }
    }
}

/// Read a `phase.json` written by `phase-diagram`, checking its schema and version.
pub fn read_phase_report(path: &Path) -> Result<PhaseReport> {
    crate::io::report::read_report(path)
}

/// Where `trajectories.png` draws its sample paths: at the first six overlays, or
/// without overlays at low, middle and high gamma (a fifth, a half and four fifths
/// along the axis) at the middle loop number. Returns (label, gamma, R).
pub fn trajectory_points(d: &PhaseDiagram, overlays: &[Overlay]) -> Vec<(String, f64, f64)> {
    if overlays.is_empty() {
        let g = &d.gamma;
        let mid = d.loop_number[d.loop_number.len() / 2];
        vec![
            ("low gamma".into(), g[g.len() / 5], mid),
            ("mid gamma".into(), g[g.len() / 2], mid),
            ("high gamma".into(), g[(4 * g.len()) / 5], mid),
        ]
    } else {
        overlays
            .iter()
            .take(6)
            .map(|o| (o.label.clone(), o.gamma, o.loop_number))
            .collect()
    }
}

/// One panel of the trajectory figure.
#[derive(Debug, Clone)]
pub struct TrajectoryPanel {
    pub label: String,
    pub settings: Settings,
}

/// One sample trajectory per panel, panel k drawing from stream `rng_for(seed, k)`
/// (drawn by `crate::plot::phase::trajectories`; `score` is each one's count of
/// obstacles with cW_p > 1).
pub fn sample_trajectories(
    panels: &[TrajectoryPanel],
    obstacles: &Obstacles,
    seed: u64,
) -> Vec<super::tangling::Trajectory> {
    panels
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let mut rng = crate::util::rng_for(seed, k as u64);
            trajectory(&p.settings, obstacles, &mut rng)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meanfield::obstacles::Lattice;

    #[test]
    fn axis_parsing_and_values() {
        let a = Axis::parse("0.1:10:3", true, "--gamma").unwrap();
        let v = a.values();
        assert!(
            (v[0] - 0.1).abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12 && (v[2] - 10.0).abs() < 1e-9
        );
        let l = Axis::parse("1:3:5", false, "--gamma").unwrap().values();
        assert_eq!(l, vec![1.0, 1.5, 2.0, 2.5, 3.0]);
        let e = Axis::parse("1:100:3", true, "x").unwrap().edges();
        assert!((e[1] - 10f64.sqrt()).abs() < 1e-9);
        for bad in ["1:2", "a:2:3", "0:2:3", "2:1:3", "1:2:0", "1:2:x"] {
            let err = Axis::parse(bad, true, "--gamma").unwrap_err().to_string();
            assert!(
                err.contains("--gamma") && err.contains("START:STOP:COUNT"),
                "{err}"
            );
        }
    }

    fn synthetic(values: impl Fn(f64, f64) -> f64, log: bool) -> PhaseDiagram {
        let ga = Axis::parse("0.1:10:21", log, "g").unwrap();
        let ra = Axis::parse("0.1:10:21", log, "r").unwrap();
        let gamma = ga.values();
        let loop_number = ra.values();
        let cells = loop_number
            .iter()
            .flat_map(|&r| gamma.iter().map(move |&g| (g, r)))
            .map(|(g, r)| Estimate {
                mean: values(g, r),
                stderr: 0.1,
                samples: 10,
            })
            .collect();
        PhaseDiagram {
            gamma_axis: ga,
            loop_axis: ra,
            gamma,
            loop_number,
            cells,
        }
    }

    #[test]
    fn contour_of_a_planar_field_is_the_exact_line() {
        // T = 2 + ln(gamma) - ln(R): the T* contour is gamma = R, exact under linear
        // interpolation in log coordinates.
        let d = synthetic(|g, r| 2.0 + g.ln() - r.ln(), true);
        let segs = d.contour(T_STAR);
        assert!(segs.len() >= 20, "{}", segs.len());
        for s in &segs {
            for p in s {
                assert!((p.0.ln() - p.1.ln()).abs() < 1e-9, "{p:?}");
            }
        }
        // A field that never crosses has no contour.
        assert!(synthetic(|_, _| 5.0, true).contour(T_STAR).is_empty());
    }

    #[test]
    fn smoothing_removes_single_cell_islands_and_keeps_a_planar_boundary() {
        // T = 2 + ln(gamma / R) / 4 with two cells kicked across T* far from the
        // boundary: the raw contour rings them, the smoothed one does not.
        let mut d = synthetic(|g, r| 2.0 + (g / r).ln() / 4.0, true);
        let ng = d.gamma.len();
        d.cells[3 * ng + 17].mean -= 1.6; // gamma >> R: T ~ 2.9, pushed to 1.3
        d.cells[17 * ng + 3].mean += 1.6; // gamma << R
        let raw = d.contour(T_STAR);
        let smooth = d.smoothed().contour(T_STAR);
        let off_diagonal = |segs: &[[(f64, f64); 2]]| {
            segs.iter()
                .filter(|s| (s[0].0.ln() - s[0].1.ln()).abs() > 1.0)
                .count()
        };
        assert!(
            off_diagonal(&raw) >= 8,
            "raw islands: {}",
            off_diagonal(&raw)
        );
        assert_eq!(off_diagonal(&smooth), 0);
        // Away from the kicked cells the boundary stays on gamma = R.
        for s in &smooth {
            assert!((s[0].0.ln() - s[0].1.ln()).abs() < 0.5, "{s:?}");
        }
        // Standard errors untouched, means averaged.
        assert_eq!(d.smoothed().cells[0].stderr, d.cells[0].stderr);
    }

    #[test]
    fn compute_is_reproducible_and_differences_are_measured() {
        let ga = Axis::parse("0.2:2:3", true, "g").unwrap();
        let ra = Axis::parse("1:3:2", true, "r").unwrap();
        let base = Settings {
            step: 0.1,
            ..Settings::paper(1.0, 1.0)
        };
        let sq = Obstacles::Lattice(Lattice::Square);
        let a = compute(ga, ra, &base, &sq, 40, 3).unwrap();
        let b = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| compute(ga, ra, &base, &sq, 40, 3).unwrap());
        assert_eq!(a.cells, b.cells);
        let d = a.difference(&b).unwrap();
        assert_eq!(d.max_abs, 0.0);
        // Cell k is the same estimate as a sequential run on stream k.
        let mut rng = crate::util::rng_for(3, 4);
        let s = Settings {
            gamma: a.gamma[1],
            loop_number: a.loop_number[1],
            ..base
        };
        let e = tangling_index(&s, &sq, 40, &mut rng, &mut Workspace::default());
        assert_eq!(a.at(1, 1), e);
        let tri = compute(
            ga,
            ra,
            &base,
            &Obstacles::Lattice(Lattice::Triangular),
            40,
            3,
        )
        .unwrap();
        let d = a.difference(&tri).unwrap();
        assert!(d.max_abs > 0.0 && d.mean_abs <= d.max_abs);
    }
}

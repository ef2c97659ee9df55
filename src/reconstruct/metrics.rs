//! Exact point-to-polyline distances and the round-trip scores of a reconstruction.

use crate::geometry::curve::polyline_length;
use crate::geometry::distance::point_segment_distance;
use crate::tangle::P3;
use serde::Serialize;

/// Exact distance from `p` to the polyline `line` (minimum over its segments).
pub(crate) fn point_polyline(p: &P3, line: &[P3]) -> f64 {
    match line.len() {
        0 => f64::INFINITY,
        1 => (p - line[0]).norm(),
        _ => line
            .windows(2)
            .map(|w| point_segment_distance(p, &w[0], &w[1]))
            .fold(f64::INFINITY, f64::min),
    }
}

/// Points along `line` at arc-length spacing at most `step` (both ends included).
///
/// Not [`crate::geometry::curve::resample_uniform`] on purpose: every input vertex is
/// kept, so a reconstruction's corners are scored where they are rather than cut by
/// resampling, and spacing varies per segment instead of being uniform over the curve.
pub(crate) fn densify(line: &[P3], step: f64) -> Vec<P3> {
    let mut out = Vec::new();
    for w in line.windows(2) {
        let n = (((w[1] - w[0]).norm() / step).ceil() as usize).max(1);
        for i in 0..n {
            out.push(w[0] + (w[1] - w[0]) * (i as f64 / n as f64));
        }
    }
    if let Some(l) = line.last() {
        out.push(*l);
    }
    out
}

/// How well a reconstructed centreline matches the true one, in the true curve's units.
#[derive(Debug, Clone, Serialize)]
pub struct CurveMatch {
    /// RMS distance of the reconstruction (densely sampled) to the true curve.
    pub rms_rec_to_true: f64,
    /// RMS distance of the true curve (densely sampled) to the reconstruction.
    pub rms_true_to_rec: f64,
    /// Largest distance of either curve to the other (a symmetric Hausdorff distance).
    pub hausdorff: f64,
    /// (reconstructed length - true length) / true length.
    pub length_error: f64,
    /// Fraction of the true curve's length lying within `tol` of the reconstruction.
    pub coverage: f64,
}

/// Compare `rec` with `truth`, sampling both every `step` and counting coverage within `tol`.
pub fn compare_curves(rec: &[P3], truth: &[P3], step: f64, tol: f64) -> CurveMatch {
    let rs = densify(rec, step);
    let ts = densify(truth, step);
    let d_rt: Vec<f64> = rs.iter().map(|p| point_polyline(p, truth)).collect();
    let d_tr: Vec<f64> = ts.iter().map(|p| point_polyline(p, rec)).collect();
    let rms = |d: &[f64]| (d.iter().map(|x| x * x).sum::<f64>() / d.len().max(1) as f64).sqrt();
    let covered = d_tr.iter().filter(|&&d| d <= tol).count() as f64 / d_tr.len().max(1) as f64;
    let lt = polyline_length(truth);
    CurveMatch {
        rms_rec_to_true: rms(&d_rt),
        rms_true_to_rec: rms(&d_tr),
        hausdorff: d_rt.iter().chain(d_tr.iter()).cloned().fold(0.0, f64::max),
        length_error: (polyline_length(rec) - lt) / lt,
        coverage: covered,
    }
}

/// A reconstructed worm matched to a true one by [`match_worms`].
#[derive(Debug, Clone, Serialize)]
pub struct WormMatch {
    pub truth: usize,
    pub rec: usize,
    /// Distances in units of h.
    #[serde(flatten)]
    pub m: CurveMatch,
}

impl WormMatch {
    /// The recovery rule of issue 9: within `rms_tol` h RMS in both directions and
    /// `len_tol` relative length.
    pub fn recovered(&self, rms_tol: f64, len_tol: f64) -> bool {
        self.m.rms_rec_to_true <= rms_tol
            && self.m.rms_true_to_rec <= rms_tol
            && self.m.length_error.abs() <= len_tol
    }
}

/// Match reconstructed worms to true ones one to one when nothing (no label) says
/// which is which, as for a binary mask: every pair whose curves come within 2 h is
/// scored (distances / h), and pairs are taken greedily by the larger of the two RMS
/// distances, smallest first, each worm used once. Returns one entry per true worm
/// (`None`: no reconstruction left for it).
pub fn match_worms(rec: &[Vec<P3>], truth: &[Vec<P3>], h: f64) -> Vec<Option<WormMatch>> {
    let mut cands: Vec<(f64, usize, usize, CurveMatch)> = Vec::new();
    for (ti, t) in truth.iter().enumerate() {
        // A cheap look first: a handful of the true curve's points against the
        // reconstruction, so that far pairs are never scored densely.
        let probe: Vec<P3> = densify(t, polyline_length(t).max(1e-12) / 8.0);
        for (ri, r) in rec.iter().enumerate() {
            let near = probe
                .iter()
                .filter(|p| point_polyline(p, r) < 2.0 * h)
                .count();
            if 2 * near < probe.len() {
                continue;
            }
            let mut m = compare_curves(r, t, 0.05 * h, h);
            m.rms_rec_to_true /= h;
            m.rms_true_to_rec /= h;
            m.hausdorff /= h;
            cands.push((m.rms_rec_to_true.max(m.rms_true_to_rec), ti, ri, m));
        }
    }
    cands.sort_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    let mut out: Vec<Option<WormMatch>> = vec![None; truth.len()];
    let mut used = vec![false; rec.len()];
    for (_, ti, ri, m) in cands {
        if out[ti].is_none() && !used[ri] {
            used[ri] = true;
            out[ti] = Some(WormMatch {
                truth: ti,
                rec: ri,
                m,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_match_hand_values() {
        let a = P3::new(0.0, 0.0, 0.0);
        let b = P3::new(2.0, 0.0, 0.0);
        assert_eq!(point_segment_distance(&P3::new(1.0, 3.0, 4.0), &a, &b), 5.0);
        assert_eq!(
            point_segment_distance(&P3::new(-3.0, 4.0, 0.0), &a, &b),
            5.0
        );
        let l = [a, b, P3::new(2.0, 2.0, 0.0)];
        assert!((point_polyline(&P3::new(3.0, 1.0, 0.0), &l) - 1.0).abs() < 1e-15);
        assert!((point_polyline(&P3::new(3.0, 3.0, 0.0), &l) - 2f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn shifted_and_truncated_curves_score_as_expected() {
        let truth: Vec<P3> = (0..=10).map(|i| P3::new(i as f64, 0.0, 0.0)).collect();
        let shifted: Vec<P3> = truth.iter().map(|p| p + P3::new(0.0, 0.3, 0.0)).collect();
        let m = compare_curves(&shifted, &truth, 0.01, 0.5);
        assert!((m.rms_rec_to_true - 0.3).abs() < 1e-12);
        assert!((m.coverage - 1.0).abs() < 1e-12 && m.length_error.abs() < 1e-12);
        let half: Vec<P3> = truth[..6].to_vec();
        let m = compare_curves(&half, &truth, 0.01, 0.1);
        assert!((m.length_error + 0.5).abs() < 1e-12);
        // points of the truth up to x = 5.1 lie within 0.1 of the half curve
        assert!((m.coverage - 0.51).abs() < 0.003, "{}", m.coverage);
        assert!(m.rms_rec_to_true < 1e-12 && (m.hausdorff - 5.0).abs() < 1e-12);
    }
}

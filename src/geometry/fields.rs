//! Strain and chirality fields over a whole tangle (main text Fig. 1F,G).
//!
//! Every worm's centreline is optionally resampled at a uniform arc-length spacing
//! first (so that fields from differently sampled sources are comparable, and so that
//! the spatial correlation weights every part of a worm equally), then measured with
//! the estimators of [`super::curve`]. Resampling goes along the interpolating cubic
//! spline ([`super::spline`]), not the polyline: polyline resampling turns the old
//! vertices into kinks and costs 10 % in curvature at comparable spacings. The result keeps the points the fields live on,
//! so plots, VTK export and [`super::correlation`] use exactly those positions.

use super::correlation::{spatial_correlations, CorrelationBin, CorrelationOptions};
use super::curve::curve_geometry;
use super::spline::resample_spline_uniform;
use crate::error::{Error, Result};
use crate::{Tangle, P3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Per-worm, per-point geometry of a tangle. Every `Vec<Vec<_>>` is indexed
/// `[worm][point]` in the order of `tangle.worms`, with `points[w].len()` entries.
#[derive(Debug, Clone, PartialEq)]
pub struct TangleFields {
    /// Worm radius h used for the strain.
    pub worm_radius: f64,
    /// The arc-length spacing requested for resampling, if any.
    pub resample_spacing: Option<f64>,
    /// Positions the fields are given at (the resampled points if resampling was asked).
    pub points: Vec<Vec<P3>>,
    /// Arc length from each worm's first point.
    pub arc_length: Vec<Vec<f64>>,
    /// Curvature kappa (1/length).
    pub curvature: Vec<Vec<f64>>,
    /// Torsion tau (1/length).
    pub torsion: Vec<Vec<f64>>,
    /// Bending strain epsilon = kappa h (dimensionless).
    pub strain: Vec<Vec<f64>>,
    /// Chirality chi = kappa^2 tau (1/length^3).
    pub chirality: Vec<Vec<f64>>,
}

/// Point-weighted summary of the fields (with uniform resampling, arc-length weighted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldSummary {
    pub points: usize,
    pub strain_mean: f64,
    pub strain_max: f64,
    pub chirality_mean: f64,
    pub chirality_abs_mean: f64,
    /// `sum chi / sum |chi|` in [-1, 1]: near 0 for an achiral tangle (the paper's
    /// finding for living tangles, Fig. 1G), +-1 if every point has the same handedness.
    /// 0 when chi vanishes everywhere.
    pub chirality_balance: f64,
}

/// Strain and chirality of every worm. `worm_radius` is h (> 0); `resample_spacing`
/// resamples each worm at that arc-length spacing along its interpolating spline first
/// (see [`super::spline::resample_spline_uniform`] for how the count is rounded).
/// Errors name the worm whose centreline cannot be used.
pub fn tangle_fields(
    tangle: &Tangle,
    worm_radius: f64,
    resample_spacing: Option<f64>,
) -> Result<TangleFields> {
    if !(worm_radius.is_finite() && worm_radius > 0.0) {
        return Err(Error::Invalid(format!(
            "worm radius must be a positive number, got {worm_radius}"
        )));
    }
    if let Some(s) = resample_spacing {
        if !(s.is_finite() && s > 0.0) {
            return Err(Error::Invalid(format!(
                "resampling spacing must be a positive number, got {s}"
            )));
        }
    }
    let per_worm: Vec<Result<(Vec<P3>, super::curve::CurveGeometry)>> = tangle
        .worms()
        .par_iter()
        .enumerate()
        .map(|(wi, w)| {
            let place = |e: Error| Error::Invalid(format!("worm {} (index {wi}): {e}", w.id));
            let pts = match resample_spacing {
                Some(s) => resample_spline_uniform(&w.points, s).map_err(place)?,
                None => w.points.clone(),
            };
            let g = curve_geometry(&pts).map_err(place)?;
            Ok((pts, g))
        })
        .collect();
    let mut f = TangleFields {
        worm_radius,
        resample_spacing,
        points: Vec::with_capacity(per_worm.len()),
        arc_length: Vec::with_capacity(per_worm.len()),
        curvature: Vec::with_capacity(per_worm.len()),
        torsion: Vec::with_capacity(per_worm.len()),
        strain: Vec::with_capacity(per_worm.len()),
        chirality: Vec::with_capacity(per_worm.len()),
    };
    for r in per_worm {
        let (pts, g) = r?;
        f.points.push(pts);
        f.strain
            .push(g.curvature.iter().map(|k| k * worm_radius).collect());
        f.arc_length.push(g.arc_length);
        f.curvature.push(g.curvature);
        f.torsion.push(g.torsion);
        f.chirality.push(g.chirality);
    }
    Ok(f)
}

/// Strain and chirality correlation curves computed in one neighbour search.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FieldCorrelations {
    pub strain: Vec<CorrelationBin>,
    pub chirality: Vec<CorrelationBin>,
}

impl TangleFields {
    pub fn n_points(&self) -> usize {
        self.points.iter().map(|p| p.len()).sum()
    }

    /// rho_C(epsilon(x), epsilon(y)) and rho_C(chi(x), chi(y)) against |x - y|
    /// (Fig. 1H,I); see [`super::correlation`].
    pub fn correlations(&self, opts: &CorrelationOptions) -> Result<FieldCorrelations> {
        let mut out = spatial_correlations(&self.points, &[&self.strain, &self.chirality], opts)?;
        let chirality = out.pop().expect("two fields");
        let strain = out.pop().expect("two fields");
        Ok(FieldCorrelations { strain, chirality })
    }

    pub fn summary(&self) -> FieldSummary {
        let n = self.n_points();
        let strain = self.strain.iter().flatten();
        let chi = self.chirality.iter().flatten();
        let strain_sum: f64 = strain.clone().sum();
        let strain_max = strain.fold(0.0, |m: f64, x| m.max(*x));
        let chi_sum: f64 = chi.clone().sum();
        let chi_abs: f64 = chi.map(|x| x.abs()).sum();
        let nf = n.max(1) as f64;
        FieldSummary {
            points: n,
            strain_mean: strain_sum / nf,
            strain_max,
            chirality_mean: chi_sum / nf,
            chirality_abs_mean: chi_abs / nf,
            chirality_balance: if chi_abs > 0.0 {
                chi_sum / chi_abs
            } else {
                0.0
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Worm;
    use std::f64::consts::PI;

    fn helix(a: f64, c: f64, n: usize, offset: P3) -> Vec<P3> {
        (0..n)
            .map(|k| {
                let t = 4.0 * PI * k as f64 / (n - 1) as f64;
                offset + P3::new(a * t.cos(), a * t.sin(), c * t)
            })
            .collect()
    }

    #[test]
    fn fields_of_two_opposite_helices() {
        let (a, c, h) = (1.0, 0.5, 0.3);
        let right = helix(a, c, 400, P3::zeros());
        let left: Vec<P3> = helix(a, c, 400, P3::new(5.0, 0.0, 0.0))
            .iter()
            .map(|p| P3::new(p.x, -p.y, p.z))
            .collect();
        let t = Tangle::new(vec![Worm::new(0, right), Worm::new(1, left)], Some(h), "mm").unwrap();
        let kappa = a / (a * a + c * c);
        let chi = kappa * kappa * c / (a * a + c * c);
        for spacing in [None, Some(0.05)] {
            let f = tangle_fields(&t, h, spacing).unwrap();
            if let Some(s) = spacing {
                for w in &f.arc_length {
                    assert!(w.windows(2).all(|d| (d[1] - d[0] - s).abs() < 0.01 * s));
                }
            }
            for w in 0..2 {
                let sign = if w == 0 { 1.0 } else { -1.0 };
                for i in 0..f.points[w].len() {
                    assert!((f.strain[w][i] - kappa * h).abs() < 1e-3 * kappa * h);
                    assert!((f.chirality[w][i] - sign * chi).abs() < 1e-3 * chi);
                }
            }
            let s = f.summary();
            assert!(s.chirality_balance.abs() < 1e-3, "{s:?}");
            assert!((s.strain_mean - kappa * h).abs() < 2e-3);
        }
    }

    #[test]
    fn bad_worm_is_named() {
        let bad = Worm::new(7, vec![P3::zeros(), P3::zeros(), P3::x()]);
        let good = Worm::new(3, vec![P3::zeros(), P3::x(), P3::y()]);
        // A repeated point never reaches the fields: the tangle refuses it, by name.
        let e = Tangle::new(vec![good.clone(), bad], None, "mm")
            .unwrap_err()
            .to_string();
        assert!(e.contains("worm 7 (index 1)"), "{e}");
        let t = Tangle::new(vec![good], None, "mm").unwrap();
        assert!(tangle_fields(&t, 0.3, None).is_ok());
        assert!(tangle_fields(&t, 0.0, None).is_err());
        assert!(tangle_fields(&t, 0.3, Some(-1.0)).is_err());
    }
}

//! The data every stage passes on: a set of worm centrelines with a radius and units.
//!
//! A `Tangle` is plain data. Readers in [`crate::io`] build it, analysis reads it,
//! reconstruction produces it and the simulator starts from it. Validation lives here
//! so that every reader rejects the same bad geometry with the same message.

use crate::error::{Error, Result};
use nalgebra::Vector3;
use std::path::Path;

/// A point or a vector in 3D, in the tangle's length unit.
pub type P3 = Vector3<f64>;

/// One worm: an ordered centreline, head and tail not distinguished unless a stage says so.
#[derive(Debug, Clone, PartialEq)]
pub struct Worm {
    /// Identifier stable across files written by tanglekit (0-based index by default).
    pub id: usize,
    /// The label this worm carried in its source (segmentation label, track id ...).
    pub label: Option<i64>,
    /// Centreline points in order along the worm.
    pub points: Vec<P3>,
}

/// A collection of worms sharing one radius and one length unit.
#[derive(Debug, Clone, PartialEq)]
pub struct Tangle {
    pub worms: Vec<Worm>,
    /// Worm (tube) radius h in `units`; `None` when the source did not say.
    pub worm_radius: Option<f64>,
    /// Length unit of all coordinates, e.g. "mm" or "sim" (the authors' simulation units).
    pub units: String,
    /// Free-form record of where the tangle came from and what was done to it.
    pub provenance: serde_json::Map<String, serde_json::Value>,
}

impl Worm {
    pub fn new(id: usize, points: Vec<P3>) -> Self {
        Worm {
            id,
            label: None,
            points,
        }
    }

    /// Sum of segment lengths.
    pub fn length(&self) -> f64 {
        self.points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }
}

impl Tangle {
    pub fn new(worms: Vec<Worm>, worm_radius: Option<f64>, units: impl Into<String>) -> Self {
        Tangle {
            worms,
            worm_radius,
            units: units.into(),
            provenance: serde_json::Map::new(),
        }
    }

    pub fn n_worms(&self) -> usize {
        self.worms.len()
    }

    pub fn n_points(&self) -> usize {
        self.worms.iter().map(|w| w.points.len()).sum()
    }

    /// The worm radius, or an error telling the user how to supply it.
    pub fn require_radius(&self, source: &Path) -> Result<f64> {
        match self.worm_radius {
            Some(h) if h.is_finite() && h > 0.0 => Ok(h),
            Some(h) => Err(Error::bad_input(
                source,
                "worm_radius",
                format!("worm radius {h} is not a positive number"),
                "pass --worm-radius H",
            )),
            None => Err(Error::bad_input(
                source,
                "worm_radius",
                "the file does not give the worm radius",
                "pass --worm-radius H (0.3 for the authors' .mat files)",
            )),
        }
    }

    /// Reject geometry no stage can use: non-finite coordinates, worms with fewer than
    /// three points, and repeated consecutive points (which make tangents undefined).
    /// `source` is only used to name the file in the error.
    pub fn validate(&self, source: &Path) -> Result<()> {
        if self.worms.is_empty() {
            return Err(Error::bad_input(
                source,
                "whole file",
                "no worms found",
                "check that the file holds at least one centreline",
            ));
        }
        for (wi, worm) in self.worms.iter().enumerate() {
            let place = format!("worm {} (index {wi})", worm.id);
            if worm.points.len() < 3 {
                return Err(Error::bad_input(
                    source,
                    place,
                    format!("has {} points, at least 3 are needed", worm.points.len()),
                    "remove the worm or supply a longer centreline",
                ));
            }
            for (pi, p) in worm.points.iter().enumerate() {
                if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                    return Err(Error::bad_input(
                        source,
                        format!("{place}, point {pi}"),
                        format!("coordinate is not finite: ({}, {}, {})", p.x, p.y, p.z),
                        "remove or interpolate the missing point",
                    ));
                }
            }
            let scale = worm.length().max(f64::MIN_POSITIVE);
            for (pi, w) in worm.points.windows(2).enumerate() {
                if (w[1] - w[0]).norm() <= 1e-12 * scale {
                    return Err(Error::bad_input(
                        source,
                        format!("{place}, points {pi} and {}", pi + 1),
                        "repeated point (zero-length segment)",
                        "remove the duplicate point",
                    ));
                }
            }
        }
        if let Some(h) = self.worm_radius {
            if !(h.is_finite() && h > 0.0) {
                return Err(Error::bad_input(
                    source,
                    "worm_radius",
                    format!("worm radius {h} is not a positive number"),
                    "fix the file or pass --worm-radius H",
                ));
            }
        }
        Ok(())
    }
}

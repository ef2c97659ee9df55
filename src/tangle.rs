//! The data every stage passes on: a set of worm centrelines with a radius and units.
//!
//! A `Tangle` is plain data. Readers in [`crate::io`] build it, analysis reads it,
//! reconstruction produces it and the simulator starts from it. It can only be built
//! valid ([`Tangle::new`] checks, [`InvalidTangle`] says why not), so every reader
//! rejects the same bad geometry with the same message and no stage re-checks it.

use crate::error::{Error, Result};
use nalgebra::Vector3;
use std::path::Path;

/// A point or a vector in 3D, in the tangle's length unit.
pub type P3 = Vector3<f64>;

/// Which ends of a worm are not the worm's own ends but where it left the field of view
/// (a volume's outer face): the centreline goes on outside, so distances from such an
/// end (the tangle spacing l) and the worm's length mean nothing about the worm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct CutEnds {
    /// The first point is a cut, not an end.
    pub start: bool,
    /// The last point is a cut, not an end.
    pub end: bool,
}

impl CutEnds {
    pub fn any(&self) -> bool {
        self.start || self.end
    }
}

/// One worm: an ordered centreline, head and tail not distinguished unless a stage says so.
#[derive(Debug, Clone, PartialEq)]
pub struct Worm {
    /// Identifier stable across files written by tanglekit (0-based index by default).
    pub id: usize,
    /// The label this worm carried in its source (segmentation label, track id ...).
    pub label: Option<i64>,
    /// Centreline points in order along the worm.
    pub points: Vec<P3>,
    /// Ends cut by the edge of the data (set by `reconstruct`; kept by tangle JSON).
    pub cut_ends: CutEnds,
}

/// The length unit of a tangle's coordinates.
///
/// It is data, not a label: `fit-gait --tangle` needs millimetres to make R = v/(alpha l)
/// dimensionless, and the simulator needs to know when coordinates are the authors'
/// simulation units (see [`Units::SIM_WORM_RADIUS`]). A format that cannot store a unit
/// reads as [`Units::Unspecified`], never as a guess, so a conversion cannot invent one.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub enum Units {
    Mm,
    Um,
    Cm,
    M,
    /// The authors' simulation units (their `.mat` files and input decks), in which
    /// the worm radius is h = 0.3.
    Sim,
    /// Pixels, as in image coordinates not yet calibrated.
    Px,
    /// The source did not say.
    #[default]
    Unspecified,
    /// A unit tanglekit does not convert but keeps as written (lower case, trimmed).
    Other(String),
}

impl Units {
    /// The worm radius of the authors' simulation units: their files store no radius,
    /// and `../shared/reference/README.md` gives h = 0.3 (points about 2h apart).
    /// This is the one place that knowledge lives.
    pub const SIM_WORM_RADIUS: f64 = 0.3;

    /// The name written into files and reports.
    pub fn name(&self) -> &str {
        match self {
            Units::Mm => "mm",
            Units::Um => "um",
            Units::Cm => "cm",
            Units::M => "m",
            Units::Sim => "sim",
            Units::Px => "px",
            Units::Unspecified => "unspecified",
            Units::Other(s) => s,
        }
    }

    /// Millimetres per unit, for the units that are physical lengths.
    pub fn to_mm(&self) -> Option<f64> {
        match self {
            Units::Mm => Some(1.0),
            Units::Um => Some(1e-3),
            Units::Cm => Some(10.0),
            Units::M => Some(1e3),
            _ => None,
        }
    }

    /// The radius a tangle in these units has when its file did not store one:
    /// only the authors' simulation units imply it.
    pub fn implied_worm_radius(&self) -> Option<f64> {
        (*self == Units::Sim).then_some(Self::SIM_WORM_RADIUS)
    }
}

impl From<&str> for Units {
    /// Reads the spellings found in files: "mm", "um"/"µm"/"micron", "sim"/"simulation",
    /// "pixel"/"px", ""/"unknown"/"unspecified"; anything else is kept as `Other`.
    fn from(s: &str) -> Self {
        let t = s.trim().to_ascii_lowercase();
        match t.as_str() {
            "mm" | "millimeter" | "millimetre" | "millimeters" | "millimetres" => Units::Mm,
            "um" | "µm" | "μm" | "micron" | "microns" | "micrometer" | "micrometre" => Units::Um,
            "cm" => Units::Cm,
            "m" => Units::M,
            "sim" | "simulation" | "simulation units" => Units::Sim,
            "px" | "pixel" | "pixels" => Units::Px,
            "" | "unknown" | "unspecified" | "none" => Units::Unspecified,
            _ => Units::Other(t),
        }
    }
}

impl From<String> for Units {
    fn from(s: String) -> Self {
        Units::from(s.as_str())
    }
}

impl From<&String> for Units {
    fn from(s: &String) -> Self {
        Units::from(s.as_str())
    }
}

impl std::fmt::Display for Units {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl serde::Serialize for Units {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for Units {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        Ok(Units::from(String::deserialize(d)?))
    }
}

/// A collection of worms sharing one radius and one length unit.
///
/// Its invariants hold by construction, so no stage re-checks them and no reader can
/// forget to: at least one worm; every worm has at least three points, all finite, with
/// no two consecutive points equal (tangents, curvature and the linking integrals are
/// undefined otherwise); the radius, when given, is finite and positive. The fields are
/// private for that reason; [`Tangle::new`] checks them and every method that changes
/// geometry or radius checks again. Provenance is free-form and stays open.
#[derive(Debug, Clone, PartialEq)]
pub struct Tangle {
    worms: Vec<Worm>,
    worm_radius: Option<f64>,
    units: Units,
    /// Free-form record of where the tangle came from and what was done to it.
    pub provenance: serde_json::Map<String, serde_json::Value>,
}

/// Why a set of worms cannot form a [`Tangle`]: the place (which worm, which point),
/// the problem and the fix. It names no file because the data may not come from one;
/// readers attach theirs with [`InvalidTangle::in_file`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{place}: {problem} ({fix})")]
pub struct InvalidTangle {
    pub place: String,
    pub problem: String,
    pub fix: String,
}

impl InvalidTangle {
    fn new(place: impl Into<String>, problem: impl Into<String>, fix: impl Into<String>) -> Self {
        InvalidTangle {
            place: place.into(),
            problem: problem.into(),
            fix: fix.into(),
        }
    }

    /// The same complaint, blamed on the file the worms were read from.
    pub fn in_file(self, source: &Path) -> Error {
        Error::bad_input(source, self.place, self.problem, self.fix)
    }
}

impl From<InvalidTangle> for Error {
    fn from(e: InvalidTangle) -> Self {
        Error::Invalid(e.to_string())
    }
}

impl Worm {
    pub fn new(id: usize, points: Vec<P3>) -> Self {
        Worm {
            id,
            label: None,
            points,
            cut_ends: CutEnds::default(),
        }
    }

    /// Sum of segment lengths.
    pub fn length(&self) -> f64 {
        crate::geometry::curve::polyline_length(&self.points)
    }

    /// The geometry checks of [`Tangle::new`] for one worm; `wi` is its index.
    fn check(&self, wi: usize) -> std::result::Result<(), InvalidTangle> {
        let place = format!("worm {} (index {wi})", self.id);
        if self.points.len() < 3 {
            return Err(InvalidTangle::new(
                place,
                format!("has {} points, at least 3 are needed", self.points.len()),
                "remove the worm or supply a longer centreline",
            ));
        }
        for (pi, p) in self.points.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(InvalidTangle::new(
                    format!("{place}, point {pi}"),
                    format!("coordinate is not finite: ({}, {}, {})", p.x, p.y, p.z),
                    "remove or interpolate the missing point",
                ));
            }
        }
        let scale = self.length().max(f64::MIN_POSITIVE);
        for (pi, w) in self.points.windows(2).enumerate() {
            if (w[1] - w[0]).norm() <= 1e-12 * scale {
                return Err(InvalidTangle::new(
                    format!("{place}, points {pi} and {}", pi + 1),
                    "repeated point (zero-length segment)",
                    "remove the duplicate point",
                ));
            }
        }
        Ok(())
    }
}

fn check_radius(worm_radius: Option<f64>) -> std::result::Result<(), InvalidTangle> {
    match worm_radius {
        Some(h) if !(h.is_finite() && h > 0.0) => Err(InvalidTangle::new(
            "worm_radius",
            format!("worm radius {h} is not a positive number"),
            "fix the file or give the worm radius (--worm-radius H, or worm_radius= in Python)",
        )),
        _ => Ok(()),
    }
}

impl Tangle {
    /// A tangle, if the worms and radius satisfy the invariants listed on [`Tangle`].
    pub fn new(
        worms: Vec<Worm>,
        worm_radius: Option<f64>,
        units: impl Into<Units>,
    ) -> std::result::Result<Self, InvalidTangle> {
        if worms.is_empty() {
            return Err(InvalidTangle::new(
                "whole file",
                "no worms found",
                "check that the file holds at least one centreline",
            ));
        }
        for (wi, worm) in worms.iter().enumerate() {
            worm.check(wi)?;
        }
        check_radius(worm_radius)?;
        Ok(Tangle {
            worms,
            worm_radius,
            units: units.into(),
            provenance: serde_json::Map::new(),
        })
    }

    /// [`Tangle::new`] with `provenance` attached.
    pub(crate) fn with_provenance(
        mut self,
        provenance: serde_json::Map<String, serde_json::Value>,
    ) -> Self {
        self.provenance = provenance;
        self
    }

    /// The worms, in file order.
    pub fn worms(&self) -> &[Worm] {
        &self.worms
    }

    /// Worm (tube) radius h in [`Tangle::units`]; `None` when the source did not say.
    pub fn worm_radius(&self) -> Option<f64> {
        self.worm_radius
    }

    /// Length unit of all coordinates.
    pub fn units(&self) -> &Units {
        &self.units
    }

    /// Give or replace the radius (the `--worm-radius` override); checked like `new`.
    pub fn set_worm_radius(&mut self, h: Option<f64>) -> std::result::Result<(), InvalidTangle> {
        check_radius(h)?;
        self.worm_radius = h;
        Ok(())
    }

    /// Relabel the coordinates' unit without touching them (for a user who knows the
    /// unit a format could not store).
    pub fn set_units(&mut self, units: impl Into<Units>) {
        self.units = units.into();
    }

    /// Mark which ends of worm `i` are cuts by the field of view. Metadata only, so it
    /// needs no check. Panics if `i` is out of range, like indexing.
    pub fn set_cut_ends(&mut self, i: usize, cut_ends: CutEnds) {
        self.worms[i].cut_ends = cut_ends;
    }

    /// Set the source label of worm `i` (metadata only). Panics if `i` is out of range.
    pub fn set_label(&mut self, i: usize, label: Option<i64>) {
        self.worms[i].label = label;
    }

    /// Replace the worms (resampled, moved, a subset ...), keeping radius, units and
    /// provenance; the new worms are checked like `new`'s.
    pub fn with_worms(self, worms: Vec<Worm>) -> std::result::Result<Self, InvalidTangle> {
        let provenance = self.provenance;
        Ok(Tangle::new(worms, self.worm_radius, self.units)?.with_provenance(provenance))
    }

    /// Move every point by `f` (a translation, a rotation ...), keeping radius, units
    /// and provenance; the moved worms are checked like `new`'s. For a change of length
    /// unit use [`Tangle::scaled`], which scales the radius too.
    pub fn map_points(&self, f: impl Fn(P3) -> P3) -> std::result::Result<Self, InvalidTangle> {
        let worms = self
            .worms
            .iter()
            .map(|w| Worm {
                points: w.points.iter().map(|&p| f(p)).collect(),
                ..w.clone()
            })
            .collect();
        self.clone().with_worms(worms)
    }

    /// Scale every coordinate and the radius by `factor` (> 0) and relabel the unit:
    /// the one way to change units, so points and radius cannot drift apart.
    pub fn scaled(
        &self,
        factor: f64,
        units: impl Into<Units>,
    ) -> std::result::Result<Self, InvalidTangle> {
        if !(factor.is_finite() && factor > 0.0) {
            return Err(InvalidTangle::new(
                "scale factor",
                format!("{factor} is not a positive number"),
                "scale by a positive finite factor",
            ));
        }
        let worms = self
            .worms
            .iter()
            .map(|w| Worm {
                points: w.points.iter().map(|p| p * factor).collect(),
                ..w.clone()
            })
            .collect();
        Ok(
            Tangle::new(worms, self.worm_radius.map(|h| h * factor), units)?
                .with_provenance(self.provenance.clone()),
        )
    }

    /// The parts, for a caller that wants to own the worms.
    pub fn into_worms(self) -> Vec<Worm> {
        self.worms
    }

    /// Radius of the cylindrical container (axis z through x = y = 0) the tangle was
    /// made in, when its source says: the authors' `diskR`. It lives in provenance so
    /// that every format can carry it, and is read here so that no stage has to know
    /// which reader put it there.
    pub(crate) fn container_radius(&self) -> Option<f64> {
        self.provenance
            .get("diskR")
            .and_then(|v| v.as_f64())
            .filter(|r| r.is_finite() && *r > 0.0)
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
            Some(h) => Ok(h),
            None => Err(Error::bad_input(
                source,
                "worm_radius",
                "the file does not give the worm radius",
                "give the worm radius (--worm-radius H, or worm_radius= in Python; 0.3 for the authors' .mat files)",
            )),
        }
    }
}

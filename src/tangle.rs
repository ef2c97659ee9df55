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
#[derive(Debug, Clone, PartialEq)]
pub struct Tangle {
    pub worms: Vec<Worm>,
    /// Worm (tube) radius h in `units`; `None` when the source did not say.
    pub worm_radius: Option<f64>,
    /// Length unit of all coordinates.
    pub units: Units,
    /// Free-form record of where the tangle came from and what was done to it.
    pub provenance: serde_json::Map<String, serde_json::Value>,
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
        self.points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }
}

impl Tangle {
    pub fn new(worms: Vec<Worm>, worm_radius: Option<f64>, units: impl Into<Units>) -> Self {
        Tangle {
            worms,
            worm_radius,
            units: units.into(),
            provenance: serde_json::Map::new(),
        }
    }

    /// Radius of the cylindrical container (axis z through x = y = 0) the tangle was
    /// made in, when its source says: the authors' `diskR`. It lives in provenance so
    /// that every format can carry it, and is read here so that no stage has to know
    /// which reader put it there.
    pub fn container_radius(&self) -> Option<f64> {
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

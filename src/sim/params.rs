//! Every number the simulator uses, with the authors' presets.
//!
//! One flat, serialisable [`Params`] holds the whole model so that a run can record
//! exactly what it used (`summary.json`, checkpoints) and a params file (TOML or JSON)
//! can override any field by name. Presets:
//!
//! - `tangling`: the authors' published input for `8_worms.mat` / `30_worms.mat`
//!   (simulation units, h = 0.3; `../shared/reference/README.md`).
//! - `untangling`: the same elastic set with the fast untangling head force of
//!   `21_worms_tangled_IC.mat` (zeta = 90).
//! - `paper`: the supplement's physical values ("Simulation parameters") in mm, g, s.
//!   The supplement does not state the head force q or the thermal noise strengths;
//!   q is set so that a worm dragged by its head through the skin drag gamma A L
//!   moves at the purple-triangle speed v = 110 mm/s (q = v gamma A L), and the
//!   thermal noises are off. Both choices are recorded like every other value.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which end of each worm carries the active head force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HeadEnd {
    First,
    Last,
    Random,
}

/// Which contact force law acts between worms (see [`super::contact`]).
///
/// The supplement writes the contact force density as
/// -int dsigma x'(s) . x'(sigma) V'(p) r_hat and says it is applied to link-link and
/// vertex-vertex pairs. The two variants differ in how they read the weight
/// x'(s) . x'(sigma) and in the vertex term:
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ContactLaw {
    /// The weight read as the product of the two line elements (rest lengths):
    /// link-link (h_eff = `heff_link` h) and vertex-vertex (`heff_vertex` h) pairs,
    /// crossing and parallel worms repel alike. The default.
    #[default]
    Supplement,
    /// The weight read literally, with an absolute value, as the authors' released
    /// MATLAB simulator does: link-link pairs only, weighted by |e_i . e_j| of the two
    /// current link vectors (parallel links repel at full strength, links crossing at
    /// right angles not at all); no vertex-vertex term. This is `worm_simulator.m`, the
    /// tangling scene.
    Authors,
    /// `worm_simulator_fast.m`, the fast untangling scene: the `authors` link-link term
    /// plus a vertex-vertex term at `heff_vertex` h weighted by |d_a . d_b|, d the
    /// vertex's tangent as a central difference (x_{a+1} - x_{a-1}) / 2 (one half-link at
    /// a worm's end), so that for straight links |d_a| is the vertex's Voronoi length and
    /// the weight is the supplement's times |cos| of the crossing angle. The script
    /// itself was not available here; this reading follows the description of its
    /// vertex term (reference README, issue 11) and should be checked against it.
    #[serde(rename = "authors-fast")]
    AuthorsFast,
}

/// How the translational contact friction -zeta A int Theta(p) (v(s) - v(sigma)) /
/// |r|^2 dsigma is discretised (see [`super::contact`]). The twist friction always
/// uses touching link pairs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FrictionPairs {
    /// Vertex pairs (the supplement's point-pair integral sampled at vertices), as the
    /// authors' released code does: vertices a, b (on different worms, or far apart on one) are coupled when a
    /// link adjacent to a touches a link adjacent to b, with weight
    /// zeta A ds_a ds_b / |x_a - x_b|^2 (Voronoi lengths ds, a full link at the ends),
    /// as a graph Laplacian on vertex velocities. The default.
    #[default]
    Vertices,
    /// Touching link pairs: weight zeta A l_i l_j / |r_mid|^2 on the difference of the
    /// link-midpoint velocities, half to each vertex (about half the vertex-pair
    /// friction per unit length of contact).
    Links,
}

/// Whether the scene has a container wall.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WallMode {
    /// `wall_radius` if set, else the file's `diskR`, else sized to fit the tangle.
    Auto,
    /// No wall.
    None,
}

/// Model and numerical parameters, in the length / mass / time units of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Name of the preset the values started from.
    pub preset: String,
    /// Rod (worm) radius h.
    pub h: f64,
    /// Young's (stretching) modulus E.
    pub e: f64,
    /// Bending modulus E_b.
    pub e_b: f64,
    /// Density rho.
    pub rho: f64,
    /// Poisson's ratio nu: shear modulus mu_b = E_b / (2 (1 + nu)).
    pub nu: f64,
    /// Internal viscous damping eta (the -eta A v'' term and its twist analogue).
    pub eta: f64,
    /// Skin drag gamma (the gamma A v term and gamma I_3 omega_3).
    pub gamma_d: f64,
    /// Contact friction zeta (c = 2 in the supplement's friction law).
    pub zeta: f64,
    /// Twist friction zeta_tw (c_tw = 4); the supplement sets zeta_tw = zeta.
    pub zeta_tw: f64,
    /// Thermal force noise strength: `<f f> = 2 D_b delta(s - s') delta(t - t')` per component.
    pub d_b: f64,
    /// Thermal torque noise strength, same convention for the twist torque density.
    pub d_tw: f64,
    /// Contact bulk modulus K.
    pub k: f64,
    /// Stiffening constant p0 of the contact potential.
    pub p0: f64,
    /// h_eff / h for link-link contact (midpoint to midpoint).
    pub heff_link: f64,
    /// h_eff / h for vertex-vertex contact.
    pub heff_vertex: f64,
    /// Pairs on the same worm whose indices differ by at most this are skipped. The
    /// supplement excludes |sigma - s| <= 2 h_eff = 2.5 h, i.e. neighbouring links
    /// (2h apart) but not links two apart (4h); the authors' code skips the same and
    /// adjacent links: 1.
    pub exclude_neighbours: usize,
    /// Contact force law: `supplement` (default) or `authors`.
    pub contact_law: ContactLaw,
    /// Discretisation of the translational friction: `vertices` (default) or `links`.
    pub friction_pairs: FrictionPairs,
    /// Contact forces on or off.
    pub contact: bool,
    /// Friction between touching segments on or off.
    pub friction: bool,
    /// Chirality number gamma = alpha / (2 pi lambda) of the head force.
    pub chirality: f64,
    /// Turning rate alpha of the head force direction.
    pub alpha: f64,
    /// Head force magnitude q.
    pub q: f64,
    /// Rotational noise D_R of the head direction.
    pub d_r: f64,
    /// Head force noise D_F: <xi_F xi_F> = 2 D_F delta(t - t') per component.
    pub d_f: f64,
    /// Active head force on or off.
    pub activity: bool,
    /// Which end is the head.
    pub head: HeadEnd,
    /// Floor plane z >= h on or off.
    pub floor: bool,
    /// Container choice (see [`WallMode`]).
    pub wall: WallMode,
    /// Container radius (cylinder axis z through x = y = 0); `None` for no wall.
    /// Set from the file's `diskR` or sized to fit by the scene builder.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_radius: Option<f64>,
    /// Time step.
    pub dt: f64,
    /// Number of steps of a run.
    pub steps: u64,
    /// Number of frames saved over the run (plus the initial one).
    pub frames: u64,
    /// Seed of every random draw.
    pub seed: u64,
    /// Seeding: target vertex spacing in units of h (the authors use 2).
    pub spacing: f64,
    /// Verlet skin of the contact candidate list, in units of h.
    pub skin: f64,
    /// Largest contact stiffness-times-substep allowed, h_sub * omega_max (leapfrog is
    /// stable below 2; the bound used is a Gershgorin over-estimate).
    pub contact_cfl: f64,
    /// Cap on contact substeps per step (the run fails rather than exceed it).
    pub max_substeps: u32,
    /// Blow-up bound: a link stretched beyond this factor (or compressed below its
    /// inverse) stops the run.
    pub max_stretch: f64,
    /// Blow-up bound on energy growth: the kinetic + elastic energy must stay below
    /// `max_energy_growth` times max(E_ref, E_floor), where E_ref is its value at the
    /// last multiple of `energy_check_every` steps (checked after every step) and
    /// E_floor is the energy scale of a healthy run (see
    /// [`super::integrator::energy_floor`]), so a start from rest does not trigger it.
    pub max_energy_growth: f64,
    /// Steps between updates of the energy reference E_ref; 0 switches the energy
    /// check off.
    pub energy_check_every: u64,
    /// Refuse a dt above the estimated elastic stability limit (`Stepper::new`). Off
    /// lets a run go ahead anyway (stability studies); the blow-up checks still stop
    /// a run that diverges.
    pub check_dt: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params::tangling()
    }
}

impl Params {
    /// The authors' tangling input (`8_worms`, `30_worms`), simulation units.
    pub fn tangling() -> Self {
        let e = 1e6;
        let nu = 0.3;
        Params {
            preset: "tangling".into(),
            h: 0.3,
            e,
            e_b: 0.1 * e,
            rho: 0.2,
            nu,
            eta: 1e2,
            gamma_d: 8.5,
            zeta: 120.0,
            zeta_tw: 120.0,
            d_b: 57.0,
            d_tw: 59.0,
            k: 20.0 * e / (3.0 * (1.0 - 2.0 * nu)),
            p0: 100.0,
            heff_link: 1.25,
            heff_vertex: 0.75,
            exclude_neighbours: 1,
            contact_law: ContactLaw::Supplement,
            friction_pairs: FrictionPairs::Vertices,
            contact: true,
            friction: true,
            chirality: 2.0,
            alpha: 10.0 * std::f64::consts::PI,
            q: 1e4,
            d_r: 20.0,
            d_f: 0.1,
            activity: true,
            head: HeadEnd::Last,
            floor: true,
            wall: WallMode::Auto,
            wall_radius: None,
            dt: 1e-4,
            steps: 40_000,
            frames: 200,
            seed: 1,
            spacing: 2.0,
            skin: 1.5,
            contact_cfl: 1.6,
            max_substeps: 64,
            max_stretch: 1.5,
            max_energy_growth: 10.0,
            energy_check_every: 100,
            check_dt: true,
        }
    }

    /// The authors' fast untangling scene (`21_worms_tangled_IC`), simulation units.
    /// E = 1e7 is what their `worm_simulator_fast.m` stretches with (10 E A at
    /// E = 1e6), not a departure: with the supplement's stretching energy
    /// E A / 2 int (|x'| - 1)^2 and E = 1e6, the head force q = 2e5 puts a tension ~q
    /// on the head links, a strain q / (E A) = 0.7, and the run blows up within ~120
    /// steps; the supplement's physical set likewise raises E tenfold (10 -> 100 kPa)
    /// for its large-head-speed runs. dt = 5e-5 (the script's is 1e-5) stays inside
    /// the stretching stability limit because contact is substepped here. E_b and K keep the authors' values (1e5 and
    /// 20 E / (3 (1 - 2 nu)) at E = 1e6). Set `e = 1e6` in a params file to run the
    /// published value. The head force (20 x the tangling one, turning at 942 rad/s)
    /// transiently compresses free heads by up to ~40 %, so the blow-up bound on link
    /// stretch is widened to 3 (runs that really diverge still stop: NaN, or stretch
    /// beyond 3).
    pub fn untangling() -> Self {
        let t = Params::tangling();
        Params {
            preset: "untangling".into(),
            e: 1e7,
            e_b: t.e_b,
            k: t.k,
            dt: 5e-5,
            steps: 80_000,
            frames: 200,
            max_stretch: 3.0,
            zeta: 90.0,
            zeta_tw: 90.0,
            chirality: 0.2,
            alpha: 300.0 * std::f64::consts::PI,
            q: 2e5,
            d_r: 25.0,
            d_f: 0.1,
            ..Params::tangling()
        }
    }

    /// The supplement's physical set (mm, g, s; 1 kPa = 1e3 g mm^-1 s^-2), purple
    /// triangle gait (alpha = 8.4 /s, lambda = 0.7 /s, v = 110 mm/s, D_R = 5 /s).
    ///
    /// rho and D_F follow the authors' input files, not the SI's text. Mapping their
    /// simulation units onto the SI's physical values fixes the scales: h 0.3 -> 0.5 mm
    /// gives L0 = 5/3 mm; E 1e6 -> 10 kPa and eta 1e2 -> 3.7 g mm^-1 s^-1 give
    /// T0 = 3.7 s and M0 = 0.2282 g, which turns the drag 8.5 into 0.113 (the SI's 0.1,
    /// a check). The same scales turn the files' rho = 0.2 into 9.86e-3 g/mm^3 (the SI
    /// says 1e-3) and D_F = 0.1 into 2.85e-4 g^2 mm^2 s^-3 (the SI says 0.3). The SI's
    /// D_F would make the head force noise 1000x the simulations the paper shows.
    pub(crate) fn paper() -> Self {
        let h: f64 = 0.5;
        let gamma_d = 0.1;
        let length = 40.0;
        let area = std::f64::consts::PI * h * h;
        let alpha = 8.4;
        let lambda = 0.7;
        Params {
            preset: "paper".into(),
            h,
            e: 1e4,
            e_b: 1e3,
            rho: 9.86e-3,
            nu: 0.3,
            eta: 3.7,
            gamma_d,
            zeta: 2.7,
            zeta_tw: 2.7,
            d_b: 0.0,
            d_tw: 0.0,
            k: 1.7e5,
            chirality: crate::numbers::chirality_number(alpha, lambda),
            alpha,
            q: 110.0 * gamma_d * area * length,
            d_r: 5.0,
            d_f: 2.85e-4,
            dt: 5e-5,
            steps: 240_000,
            ..Params::tangling()
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "tangling" => Ok(Params::tangling()),
            "untangling" => Ok(Params::untangling()),
            "paper" => Ok(Params::paper()),
            other => Err(Error::Invalid(format!(
                "unknown preset '{other}' (choose tangling, untangling or paper)"
            ))),
        }
    }

    /// Override fields from a TOML or JSON file (by extension). Unknown keys are errors,
    /// so a misspelt parameter is never silently ignored.
    pub fn apply_file(&self, path: &Path) -> Result<Self> {
        let text = String::from_utf8(crate::io::read_bytes(path)?).map_err(|_| {
            Error::bad_input(path, "whole file", "not UTF-8 text", "save it as UTF-8")
        })?;
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        let overrides: serde_json::Value = match ext.as_str() {
            "toml" => {
                let v: toml::Value = toml::from_str(&text).map_err(|e| {
                    // toml's Display draws a multi-line caret diagram; one line with the
                    // place reads better among the other errors.
                    let place = e
                        .span()
                        .map(|sp| {
                            let before = &text[..sp.start.min(text.len())];
                            let line = before.matches('\n').count() + 1;
                            let col = before.len() - before.rfind('\n').map_or(0, |k| k + 1) + 1;
                            format!("TOML line {line}, column {col}")
                        })
                        .unwrap_or_else(|| "TOML".into());
                    Error::bad_input(
                        path,
                        place,
                        e.message().replace('\n', "; "),
                        "fix the TOML syntax (name = value, one per line)",
                    )
                })?;
                serde_json::to_value(v).map_err(|e| Error::Invalid(e.to_string()))?
            }
            "json" => serde_json::from_str(&text).map_err(|e| {
                Error::bad_input(
                    path,
                    format!("line {}", e.line()),
                    e.to_string(),
                    "fix the JSON syntax",
                )
            })?,
            _ => {
                return Err(Error::bad_input(
                    path,
                    "file name",
                    format!("unknown params format '.{ext}'"),
                    "use a .toml or .json file of parameter = value lines",
                ))
            }
        };
        self.apply_value(&overrides)
            .map_err(|e| Error::bad_input(path, "parameters", e, "see the parameter keys in the README (simulate) or `tanglekit::sim::params::Params`"))
    }

    /// Override fields from a JSON object of name -> value.
    pub fn apply_value(&self, overrides: &serde_json::Value) -> std::result::Result<Self, String> {
        let serde_json::Value::Object(over) = overrides else {
            return Err("expected a table of name = value".into());
        };
        let mut base = serde_json::to_value(self).map_err(|e| e.to_string())?;
        if let serde_json::Value::Object(m) = &mut base {
            for (k, v) in over {
                m.insert(k.clone(), v.clone());
            }
        }
        let p: Params = match serde_json::from_value(base) {
            Ok(p) => p,
            Err(e) => {
                // serde names the type it wanted but not the key it was reading; find the
                // key by trying each override alone, so the user sees which line to fix.
                let alone = serde_json::to_value(self).map_err(|e| e.to_string())?;
                for (k, v) in over {
                    let mut one = alone.clone();
                    if let serde_json::Value::Object(m) = &mut one {
                        m.insert(k.clone(), v.clone());
                    }
                    if let Err(e1) = serde_json::from_value::<Params>(one) {
                        return Err(format!("key '{k}' = {v}: {e1}"));
                    }
                }
                return Err(e.to_string());
            }
        };
        p.check().map_err(|e| e.to_string())?;
        Ok(p)
    }

    /// Reject values the model cannot run with.
    pub fn check(&self) -> Result<()> {
        let pos = [
            ("h", self.h),
            ("e", self.e),
            ("rho", self.rho),
            ("dt", self.dt),
            ("spacing", self.spacing),
            ("heff_link", self.heff_link),
            ("heff_vertex", self.heff_vertex),
            ("contact_cfl", self.contact_cfl),
            ("max_stretch", self.max_stretch - 1.0),
            ("max_energy_growth", self.max_energy_growth - 1.0),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Invalid(format!(
                    "parameter {name} = {v} must be a positive number"
                )));
            }
        }
        let nonneg = [
            ("e_b", self.e_b),
            ("eta", self.eta),
            ("gamma_d", self.gamma_d),
            ("zeta", self.zeta),
            ("zeta_tw", self.zeta_tw),
            ("d_b", self.d_b),
            ("d_tw", self.d_tw),
            ("k", self.k),
            ("p0", self.p0),
            ("chirality", self.chirality),
            ("alpha", self.alpha),
            ("q", self.q),
            ("d_r", self.d_r),
            ("d_f", self.d_f),
            ("skin", self.skin),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Invalid(format!(
                    "parameter {name} = {v} must be a non-negative number"
                )));
            }
        }
        if !(self.nu > -1.0 && self.nu < 0.5) {
            return Err(Error::Invalid(format!(
                "parameter nu = {} must lie in (-1, 0.5)",
                self.nu
            )));
        }
        if let Some(r) = self.wall_radius {
            if !(r.is_finite() && r > self.h) {
                return Err(Error::Invalid(format!(
                    "wall_radius = {r} must exceed the rod radius h = {}",
                    self.h
                )));
            }
        }
        if self.max_substeps == 0 {
            return Err(Error::Invalid("max_substeps must be at least 1".into()));
        }
        Ok(())
    }

    /// Cross-section area A = pi h^2.
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * self.h * self.h
    }
    /// Bending moment of inertia I = pi h^4 / 4.
    pub fn inertia_i(&self) -> f64 {
        std::f64::consts::PI * self.h.powi(4) / 4.0
    }
    /// Twist moment J = I_3 = pi h^4 / 2.
    pub(crate) fn inertia_j(&self) -> f64 {
        std::f64::consts::PI * self.h.powi(4) / 2.0
    }
    /// Shear modulus mu_b = E_b / (2 + 2 nu).
    pub(crate) fn mu_b(&self) -> f64 {
        self.e_b / (2.0 + 2.0 * self.nu)
    }
    /// Switching rate lambda = alpha / (2 pi gamma) (zero chirality never switches... it
    /// switches infinitely fast; we return infinity and let the activity code clamp).
    pub fn lambda(&self) -> f64 {
        if self.chirality > 0.0 {
            crate::numbers::switching_rate(self.alpha, self.chirality)
        } else {
            f64::INFINITY
        }
    }
    /// Switch damping, noise and activity off: the conservative rod used by energy tests.
    pub fn conservative(mut self) -> Self {
        self.eta = 0.0;
        self.gamma_d = 0.0;
        self.zeta = 0.0;
        self.zeta_tw = 0.0;
        self.d_b = 0.0;
        self.d_tw = 0.0;
        self.activity = false;
        self.friction = false;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_match_the_reference_tables() {
        let t = Params::tangling();
        assert!((t.k - 1.0e6 * 20.0 / 1.2).abs() < 1e-6);
        assert!((t.lambda() - 2.5).abs() < 1e-12);
        let u = Params::untangling();
        assert!((u.lambda() - 750.0).abs() < 1e-9);
        assert_eq!((u.e_b, u.k), (t.e_b, t.k));
        assert_eq!(u.zeta, 90.0);
        let p = Params::paper();
        assert!((p.chirality - 1.91).abs() < 0.01);
        assert!((p.mu_b() - 1e3 / 2.6).abs() < 1e-9);
    }

    #[test]
    fn overrides_apply_and_unknown_keys_fail() {
        let t = Params::tangling();
        let p = t
            .apply_value(&serde_json::json!({"q": 5.0, "wall_radius": 10.0}))
            .unwrap();
        assert_eq!(p.q, 5.0);
        assert_eq!(p.wall_radius, Some(10.0));
        assert_eq!(p.e, t.e);
        let err = t.apply_value(&serde_json::json!({"qq": 5.0})).unwrap_err();
        assert!(err.contains("qq"), "{err}");
        assert!(t.apply_value(&serde_json::json!({"dt": -1.0})).is_err());
        let a = t
            .apply_value(&serde_json::json!({"contact_law": "authors"}))
            .unwrap();
        assert_eq!(a.contact_law, ContactLaw::Authors);
        assert_eq!(serde_json::to_value(&a).unwrap()["contact_law"], "authors");
        assert_eq!(t.contact_law, ContactLaw::Supplement);
        let f = t
            .apply_value(&serde_json::json!({"contact_law": "authors-fast"}))
            .unwrap();
        assert_eq!(f.contact_law, ContactLaw::AuthorsFast);
        assert_eq!(
            serde_json::to_value(&f).unwrap()["contact_law"],
            "authors-fast"
        );
        assert!(t
            .apply_value(&serde_json::json!({"contact_law": "other"}))
            .is_err());
        let l = t
            .apply_value(&serde_json::json!({"friction_pairs": "links"}))
            .unwrap();
        assert_eq!(l.friction_pairs, FrictionPairs::Links);
        assert_eq!(serde_json::to_value(&l).unwrap()["friction_pairs"], "links");
        assert_eq!(
            serde_json::to_value(&t).unwrap()["friction_pairs"],
            "vertices"
        );
    }
}

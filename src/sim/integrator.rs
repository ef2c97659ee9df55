//! The time stepper: velocity Verlet for the elastic forces, with the stiff contact
//! springs sub-cycled inside each step (r-RESPA multiple time stepping) and all
//! dissipation applied implicitly at the end of the step.
//!
//! One step of size dt:
//! 0. this step's head force and thermal noise are drawn and held constant over
//!    the step (half applied with each kick, so a steadily pulled head carries no
//!    spurious velocity jump into the viscous solve);
//! 1. half kick with the cached elastic forces and torques and the external forces;
//! 2. s contact substeps of h = dt / s, each a kick-drift-kick with the contact forces,
//!    the floor z >= h and the container wall enforced as hard constraints after
//!    every drift (position projected, outward velocity removed);
//! 3. twist angles drift, reference frames are carried along (parallel transport);
//! 4. elastic forces at the new positions; half kick with them and the external forces
//!    (plus the explicit twist-friction torque);
//! 5. one backward-Euler solve for drag, internal viscosity and friction
//!    ([`super::damping`]).
//!
//! Stability limits. The elastic part is explicit: dt omega_el < 2 with
//! omega_el^2 <= 4 E / (rho l^2) + 64 E_b I / (rho A l^4) (stretch dominates; for the
//! authors' set with l = 2h, dt omega_el = 0.78 at dt = 1e-4, so dt up to ~2.5e-4 is
//! stable). The contact springs are far stiffer (a single touching link pair at the
//! authors' K has h omega = 1.5 at h = 1e-4, and V'' grows as p0 p^2): the substep
//! count s is chosen every step from a Gershgorin bound on the contact stiffness of
//! pairs within reach, so h omega_c <= `contact_cfl`. Dissipation is unconditionally
//! stable. `Stepper::new` refuses a dt above the elastic limit.
//!
//! Blow-up detection: a non-finite coordinate, a link stretched beyond `max_stretch`
//! (or compressed below its inverse), more contact substeps than `max_substeps`, or an
//! energy jump stop the run with a [`crate::Error::Numerical`] naming the step. The
//! energy check: after every step the kinetic (translation and twist) plus elastic
//! energy E must stay below `max_energy_growth` (default 10) times max(E_ref,
//! E_floor), where E_ref is E at the last step that was a multiple of
//! `energy_check_every` (default 100; at the start, E of that state; a checkpoint
//! carries it, [`Stepper::energy_reference`], so that a resumed run is stopped where
//! the original would be) and
//! E_floor ([`energy_floor`]) is the energy scale of a healthy run: per worm, the
//! stretch energy of one link held at the stretch bound plus the kinetic energy of
//! the worm towed by its head at the drag-limited speed q / (gamma A L). A start from
//! rest therefore has room to spin up (over 3000 to 6000 steps of each preset on the
//! authors' scenes E never exceeded 0.71 max(E_ref, E_floor): 14 times below the
//! bound), while an unstable mode, growing geometrically, trips the check within a few
//! steps. With the published moduli the fastest unstable mode is stretching, and the
//! stretch bound fires first or in the same step; the energy check is what catches
//! divergence that barely stretches links (bending, twist, velocity: bending-stiff
//! worms at three times their stable dt stop at step 3). The check costs one pass over
//! the velocities per step; the elastic energy comes with the forces.

use super::activity::Activity;
use super::contact::{
    self, ContactList, ContactReport, FrictionPair, RodTopology, VertexFrictionPair,
};
use super::damping::{self, DampingScratch};
use super::elastic::{self, ElasticReport, Moduli};
use super::params::{FrictionPairs, Params};
use super::rod::RodSystem;
use crate::error::{Error, Result};
use crate::tangle::P3;

/// Running counters of the stepper.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepStats {
    pub steps: u64,
    pub substeps: u64,
    pub max_substeps: u32,
    pub list_builds: u64,
    pub last_contact: ContactReport,
    pub max_p_seen: f64,
}

/// Energies of the current state.
#[derive(Debug, Clone, Copy)]
pub struct Energies {
    pub kinetic: f64,
    pub elastic: elastic::ElasticEnergy,
    pub contact: f64,
}

impl Energies {
    pub fn total(&self) -> f64 {
        self.kinetic + self.elastic.total() + self.contact
    }
}

/// Owns the parameters, the contact list and all scratch; the state lives in
/// [`RodSystem`] and [`Activity`].
pub struct Stepper {
    /// Shared so that a step can hold the parameters while it borrows the scratch
    /// mutably, without copying them every step.
    params: std::sync::Arc<Params>,
    moduli: Moduli,
    topo: RodTopology,
    list: ContactList,
    f_el: Vec<P3>,
    tau_el: Vec<f64>,
    f_c: Vec<P3>,
    f_ext: Vec<P3>,
    tau_ext: Vec<f64>,
    fric: Vec<FrictionPair>,
    vfric: Vec<VertexFrictionPair>,
    vfric_cand: Vec<(u32, u32)>,
    scratch: Vec<f64>,
    damp: DampingScratch,
    /// Step at which the cached forces were computed (None: recompute).
    cache_at: Option<u64>,
    pub stats: StepStats,
    pub last_elastic: Option<ElasticReport>,
    /// Extra constant force per vertex (tests, loading scenarios); empty for none.
    pub applied: Vec<P3>,
    /// Edges whose twist angle is held fixed (clamped material frames).
    pub clamp_theta: Vec<usize>,
    /// Energy floor of the blow-up check ([`energy_floor`]).
    pub energy_floor: f64,
    /// (step, kinetic + elastic energy) of the energy check's reference.
    energy_ref: (u64, f64),
}

/// Energy floor E_floor of the energy-jump check: summed over worms,
/// (1/2) E A l (max_stretch - 1)^2 (one link of the worm's mean rest length l at the
/// stretch bound) plus, with activity and drag on, (1/2) M v^2 with M = rho A L and
/// v = q / (gamma_d A L) (the worm towed by its head at the drag-limited speed).
pub fn energy_floor(sys: &RodSystem, p: &Params) -> f64 {
    let a = p.area();
    sys.rods
        .iter()
        .map(|rod| {
            let len: f64 = sys.rest_len[rod.edges()].iter().sum();
            let l = len / (rod.n - 1) as f64;
            let strain = 0.5 * p.e * a * l * (p.max_stretch - 1.0).powi(2);
            let tow = if p.activity && p.gamma_d > 0.0 {
                let v = p.q / (p.gamma_d * a * len);
                0.5 * p.rho * a * len * v * v
            } else {
                0.0
            };
            strain + tow
        })
        .sum()
}

/// Largest elastic angular frequency bound for links of length `l`.
pub(crate) fn elastic_omega(p: &Params, l: f64) -> f64 {
    let a = p.area();
    (4.0 * p.e / (p.rho * l * l)
        + 64.0 * p.e_b * p.inertia_i() / (p.rho * a * l.powi(4))
        + 4.0 * p.mu_b() / (p.rho * l * l))
        .sqrt()
}

impl Stepper {
    pub fn new(sys: &RodSystem, params: &Params) -> Result<Self> {
        params.check()?;
        let lmin = sys.rest_len.iter().cloned().fold(f64::INFINITY, f64::min);
        let w = elastic_omega(params, lmin);
        if params.check_dt && params.dt * w > 1.9 {
            return Err(Error::Invalid(format!(
                "dt = {} is above the elastic stability limit {:.3e} for links of rest length {lmin:.3} (dt omega_el = {:.2} > 1.9); lower --dt",
                params.dt,
                1.9 / w,
                params.dt * w
            )));
        }
        let nv = sys.n_vertices();
        let ne = sys.n_edges();
        let moduli = Moduli::from_params(params);
        let e0 = sys.kinetic_energy() + elastic::elastic_energy(sys, &moduli).total();
        Ok(Stepper {
            params: std::sync::Arc::new(params.clone()),
            moduli,
            topo: RodTopology::new(sys),
            list: ContactList::default(),
            f_el: vec![P3::zeros(); nv],
            tau_el: vec![0.0; ne],
            f_c: vec![P3::zeros(); nv],
            f_ext: vec![P3::zeros(); nv],
            tau_ext: vec![0.0; ne],
            fric: Vec::new(),
            vfric: Vec::new(),
            vfric_cand: Vec::new(),
            scratch: Vec::new(),
            damp: DampingScratch::default(),
            cache_at: None,
            stats: StepStats::default(),
            last_elastic: None,
            applied: Vec::new(),
            clamp_theta: Vec::new(),
            energy_floor: energy_floor(sys, params),
            energy_ref: (sys.step, e0),
        })
    }

    fn contact_eval(&mut self, sys: &RodSystem) -> ContactReport {
        self.f_c.iter_mut().for_each(|f| *f = P3::zeros());
        if !self.params.contact {
            return ContactReport {
                min_link_distance: f64::INFINITY,
                ..Default::default()
            };
        }
        contact::contact_forces(sys, &self.topo, &self.list, &self.params, &mut self.f_c)
    }

    fn ensure_list(&mut self, sys: &RodSystem, dt: f64) {
        if self.params.contact && self.list.needs_rebuild(sys, dt) {
            self.list.build(sys, &self.topo, &self.params);
            self.stats.list_builds += 1;
        }
    }

    fn refresh_cache(&mut self, sys: &RodSystem) {
        if self.cache_at != Some(sys.step) {
            let rep = elastic::elastic_forces(sys, &self.moduli, &mut self.f_el, &mut self.tau_el);
            self.last_elastic = Some(rep);
            self.ensure_list(sys, 0.0);
            self.stats.last_contact = self.contact_eval(sys);
            self.cache_at = Some(sys.step);
        }
    }

    /// (step, energy) the energy check compares against, for checkpoints.
    pub fn energy_reference(&self) -> (u64, f64) {
        self.energy_ref
    }

    /// Continue the energy check from a checkpoint's reference.
    pub(crate) fn set_energy_reference(&mut self, r: (u64, f64)) {
        self.energy_ref = r;
    }

    /// Rebuild the contact list at the next step (done at checkpoints, so that a run
    /// resumed from one rebuilds at the same steps as the original).
    pub(crate) fn rebuild_contacts_next(&mut self) {
        self.list.invalidate();
    }

    /// Energies of the current state (kinetic, elastic, contact).
    pub fn energies(&mut self, sys: &RodSystem) -> Energies {
        self.refresh_cache(sys);
        Energies {
            kinetic: sys.kinetic_energy(),
            elastic: self.last_elastic.map(|r| r.energy).unwrap_or_default(),
            contact: self.stats.last_contact.energy,
        }
    }

    /// Contact report of the current state.
    pub fn contact_report(&mut self, sys: &RodSystem) -> ContactReport {
        self.refresh_cache(sys);
        self.stats.last_contact
    }

    fn constrain(&self, sys: &mut RodSystem) {
        let h = self.params.h;
        if self.params.floor {
            for (x, v) in sys.x.iter_mut().zip(sys.v.iter_mut()) {
                if x.z < h {
                    x.z = h;
                    if v.z < 0.0 {
                        v.z = 0.0;
                    }
                }
            }
        }
        if let Some(r) = self.params.wall_radius {
            let rin = r - h;
            let rin2 = rin * rin;
            for (x, v) in sys.x.iter_mut().zip(sys.v.iter_mut()) {
                let r2 = x.x * x.x + x.y * x.y;
                if r2 > rin2 {
                    let rho = r2.sqrt();
                    let (nx, ny) = (x.x / rho, x.y / rho);
                    x.x = nx * rin;
                    x.y = ny * rin;
                    let vr = v.x * nx + v.y * ny;
                    if vr > 0.0 {
                        v.x -= vr * nx;
                        v.y -= vr * ny;
                    }
                }
            }
        }
    }

    /// The parameters the stepper was built with.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The Verlet list of candidate contact pairs as last built.
    pub fn contact_list(&self) -> &ContactList {
        &self.list
    }

    /// Which rod and vertices every edge and vertex index belongs to.
    pub fn rod_topology(&self) -> &RodTopology {
        &self.topo
    }

    /// Advance the system by one step.
    pub fn step(&mut self, sys: &mut RodSystem, act: &mut Activity) -> Result<()> {
        let p = std::sync::Arc::clone(&self.params);
        let dt = p.dt;
        self.refresh_cache(sys);
        let step_index = sys.step;
        // 0. this step's head forces and noise, held constant over the step.
        self.f_ext.iter_mut().for_each(|f| *f = P3::zeros());
        self.tau_ext.iter_mut().for_each(|t| *t = 0.0);
        act.forces(sys, &p, step_index, &mut self.f_ext, &mut self.tau_ext);
        for (f, a) in self.f_ext.iter_mut().zip(&self.applied) {
            *f += a;
        }
        // 1. half kick (elastic and external forces, velocity-Verlet style).
        for i in 0..sys.n_vertices() {
            sys.v[i] += (self.f_el[i] + self.f_ext[i]) * (0.5 * dt / sys.mass[i]);
        }
        for e in 0..sys.n_edges() {
            sys.omega[e] += (self.tau_el[e] + self.tau_ext[e]) * (0.5 * dt / sys.edge_inertia[e]);
        }
        for &e in &self.clamp_theta {
            sys.omega[e] = 0.0;
        }
        // 2. contact substeps.
        let mut s = 1u32;
        if p.contact {
            self.ensure_list(sys, dt);
            if self.cache_at != Some(sys.step) || self.stats.list_builds != self.list.builds {
                self.stats.last_contact = self.contact_eval(sys);
            }
            let margin = 0.25 * self.list.skin;
            let w2 = contact::contact_omega2(
                sys,
                &self.topo,
                &self.list,
                &p,
                margin,
                dt,
                &mut self.scratch,
            );
            let need = (dt * w2.sqrt() / p.contact_cfl).ceil();
            if !need.is_finite() || need > p.max_substeps as f64 {
                return Err(Error::Numerical(format!(
                    "step {step_index}: contact stiffness needs {need} substeps (max_substeps = {}); largest overlap p = {:.3}. Lower dt or raise max_substeps",
                    p.max_substeps, self.stats.last_contact.max_p
                )));
            }
            s = (need as u32).max(1);
        }
        let h = dt / s as f64;
        for _ in 0..s {
            if p.contact {
                for i in 0..sys.n_vertices() {
                    sys.v[i] += self.f_c[i] * (0.5 * h / sys.mass[i]);
                }
            }
            for i in 0..sys.n_vertices() {
                let dv = sys.v[i] * h;
                sys.x[i] += dv;
            }
            self.constrain(sys);
            let rep = self.contact_eval(sys);
            self.stats.last_contact = rep;
            if p.contact {
                for i in 0..sys.n_vertices() {
                    sys.v[i] += self.f_c[i] * (0.5 * h / sys.mass[i]);
                }
            }
        }
        self.stats.substeps += s as u64;
        self.stats.max_substeps = self.stats.max_substeps.max(s);
        self.stats.max_p_seen = self.stats.max_p_seen.max(self.stats.last_contact.max_p);
        // 3. twist drift and frames.
        for e in 0..sys.n_edges() {
            sys.theta[e] += sys.omega[e] * dt;
        }
        sys.update_frames();
        // 4. new elastic forces, second half kick with them and the external forces;
        // the twist friction torque (explicit, velocity-driven) acts over the whole step.
        let rep = elastic::elastic_forces(sys, &self.moduli, &mut self.f_el, &mut self.tau_el);
        self.last_elastic = Some(rep);
        for t in self.tau_ext.iter_mut() {
            *t *= 0.5;
        }
        if p.contact {
            contact::friction_pairs(sys, &self.topo, &self.list, &p, &mut self.fric);
            if p.friction_pairs == FrictionPairs::Vertices {
                contact::vertex_friction_pairs(
                    sys,
                    &self.topo,
                    &p,
                    &self.fric,
                    &mut self.vfric_cand,
                    &mut self.vfric,
                );
            } else {
                self.vfric.clear();
            }
            if p.zeta_tw > 0.0 {
                contact::twist_friction_torques(sys, &self.fric, &mut self.tau_ext);
            }
        } else {
            self.fric.clear();
            self.vfric.clear();
        }
        for i in 0..sys.n_vertices() {
            sys.v[i] += (self.f_el[i] + self.f_ext[i]) * (0.5 * dt / sys.mass[i]);
        }
        for e in 0..sys.n_edges() {
            sys.omega[e] += (self.tau_el[e] * 0.5 + self.tau_ext[e]) * (dt / sys.edge_inertia[e]);
        }
        for &e in &self.clamp_theta {
            sys.omega[e] = 0.0;
        }
        // 5. implicit dissipation.
        if p.gamma_d > 0.0 || p.eta > 0.0 || !self.fric.is_empty() {
            damping::apply(sys, &p, &self.fric, &self.vfric, dt, &mut self.damp);
        }
        for &e in &self.clamp_theta {
            sys.omega[e] = 0.0;
        }
        self.constrain(sys);
        sys.step += 1;
        sys.time = sys.step as f64 * dt;
        self.cache_at = Some(sys.step);
        self.stats.steps += 1;
        // Blow-up checks.
        let finite = sys
            .x
            .iter()
            .chain(sys.v.iter())
            .all(|x| x.iter().all(|c| c.is_finite()))
            && sys.theta.iter().all(|t| t.is_finite());
        if !finite {
            return Err(Error::Numerical(format!(
                "step {step_index}: a coordinate became non-finite"
            )));
        }
        let stretched = rep.max_stretch > p.max_stretch || rep.min_stretch < 1.0 / p.max_stretch;
        if p.energy_check_every > 0 {
            let e = sys.kinetic_energy() + rep.energy.total();
            let (s0, e0) = self.energy_ref;
            let bound = p.max_energy_growth * e0.max(self.energy_floor);
            if e.is_nan() || e > bound {
                let also = if stretched {
                    format!(
                        "; link stretch also out of bounds ({:.3} / {:.3})",
                        rep.min_stretch, rep.max_stretch
                    )
                } else {
                    String::new()
                };
                return Err(Error::Numerical(format!(
                    "step {step_index}: energy jump, kinetic + elastic energy {e:.3e} exceeds {} x max({e0:.3e} at step {s0}, floor {:.3e}){also}; the run blew up. Lower dt",
                    p.max_energy_growth, self.energy_floor
                )));
            }
            if sys.step % p.energy_check_every == 0 {
                self.energy_ref = (sys.step, e);
            }
        }
        if stretched {
            return Err(Error::Numerical(format!(
                "step {step_index}: a link reached stretch {:.3} / {:.3} (bound {}); the run blew up. Lower dt",
                rep.min_stretch, rep.max_stretch, p.max_stretch
            )));
        }
        Ok(())
    }
}

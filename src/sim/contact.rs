//! Contact and friction between rods (supplement "Elastic model").
//!
//! Two contact laws, chosen by `Params::contact_law`:
//!
//! - `supplement` (default): contact acts between link midpoints (h_eff = 1.25 h) and
//!   between vertices (h_eff = 0.75 h) that are not near neighbours on the same worm.
//!   With p = 1 - |r| / (2 h_eff) the pair energy is 2 h_eff w V(p),
//!   V(p) = K p^2/2 + K p0 (p^4/4 + p^6/6 + p^8/8) for p > 0, so the force on the first
//!   element is w V'(p) r_hat, the supplement's integrand dV/dp r_hat with the
//!   line-element weight w (the product of the two rest lengths). The supplement's
//!   weight x'(s) . x'(sigma) is read as the product of line elements |x'(s)||x'(sigma)|:
//!   taken literally as a dot product it would vanish for crossing worms and let them
//!   pass through each other.
//! - `authors`: the law of the authors' released MATLAB simulator (its non-fast contact
//!   routine): link-link pairs only, the same V'(p) r_hat along the midpoint separation
//!   but weighted by |e_i . e_j|, the absolute dot product of the two current
//!   (unnormalised) link vectors, i.e. the supplement's x'(s) . x'(sigma) taken
//!   literally, with an absolute value; no vertex-vertex term. Parallel links repel at
//!   full strength, links crossing at an angle phi with |cos phi|, so two worms
//!   crossing at right angles feel no normal force and can be pushed through each
//!   other. The force is not the gradient of an energy (the weight's dependence on the
//!   link directions is not differentiated); the reported contact energy is
//!   2 h_eff |e_i . e_j| V(p), for monitoring only.
//!
//! Forces are central and pairwise under both laws, so they are equal and opposite and
//! sum to zero to rounding. Pairs on the same worm whose link (vertex) indices differ by
//! at most `exclude_neighbours` (1: the same and adjacent links, as in the supplement's
//! |sigma - s| > 2 h_eff and in the authors' code) do not interact.
//!
//! Candidates come from a cell list (cells at least cutoff + skin wide, items sorted by
//! cell so the search is O(N log N)) and are kept as a Verlet list until some vertex has
//! moved far enough that a pair could have crossed the skin. Pairs are stored sorted,
//! and only pairs inside the cutoff contribute, so the summation order (hence every
//! bit of the result) does not depend on when the list was rebuilt.
//!
//! Friction (both laws): the supplement's -zeta A int_{|sigma - s| > 2h} dsigma
//! Theta[p(s, sigma)] (v(s) - v(sigma)) / |r(s, sigma)|^2, an integral over point pairs,
//! enters the implicit velocity solve ([`super::damping`]); this module supplies the
//! pairs and coefficients. Two discretisations (`Params::friction_pairs`):
//!
//! - `vertices` (default, [`vertex_friction_pairs`]): vertex pairs, as in the authors'
//!   released code. Vertices a and b are coupled when a link adjacent to a touches
//!   (p > 0 at the link-link reach) a link adjacent to b, each pair once (an OR mask),
//!   with weight zeta A ds_a ds_b / |x_a - x_b|^2 (Voronoi lengths; a free end counts
//!   its whole link, twice the half-link), as a graph Laplacian on vertex velocities.
//!   This is the point-pair sum of the integral on the vertices. For two parallel
//!   worms touching at 2h with links of 2h, each vertex pairs with the facing vertex
//!   and its two neighbours: friction zeta A (1/(2h) + 1/(2h)) = zeta A / h per unit
//!   length and unit sliding speed.
//! - `links`: touching link pairs, weight zeta A l_i l_j / |r_mid|^2 on the difference
//!   of the link-midpoint velocities, half to each vertex. In the geometry above only
//!   facing links touch (the next ones are 2 sqrt 2 h > 2.5 h apart), giving
//!   zeta A / (2h): half the vertex-pair value, because the point-pair integrand is
//!   sampled only at the closest pair of each touching link pair.
//!
//! The continuum integral itself (Theta at the link-link reach 2.5 h) gives
//! 2 / d atan(sqrt((2.5 h)^2 - d^2) / d) zeta A for parallel worms d apart, 1.07 zeta A / h
//! at d = 2h: between the two (`vertices` is 55 % above it, `links` 22 % below), so neither
//! is exact; `vertices` is the default as the authors' discretisation, the one their
//! published zeta was used with (BENCHMARKS.md, "Behaviour").
//!
//! The twist friction zeta_tw J Theta(p) / |r|^4 uses the touching link pairs under
//! both ([`twist_friction_torques`]).

use super::params::{ContactLaw as Law, Params};
use super::rod::RodSystem;
use crate::tangle::P3;

/// Contact potential V(p) (zero for p <= 0).
pub(crate) fn potential(k: f64, p0: f64, p: f64) -> f64 {
    if p <= 0.0 {
        return 0.0;
    }
    let p2 = p * p;
    let p4 = p2 * p2;
    k * (0.5 * p2 + p0 * (p4 / 4.0 + p4 * p2 / 6.0 + p4 * p4 / 8.0))
}

/// dV/dp.
pub(crate) fn potential_d1(k: f64, p0: f64, p: f64) -> f64 {
    if p <= 0.0 {
        return 0.0;
    }
    let p2 = p * p;
    k * (p + p0 * p * p2 * (1.0 + p2 + p2 * p2))
}

/// d^2V/dp^2 (the stiffness the substep count is chosen from; K at p = 0+).
pub(crate) fn potential_d2(k: f64, p0: f64, p: f64) -> f64 {
    let p = p.max(0.0);
    let p2 = p * p;
    k * (1.0 + p0 * (3.0 * p2 + 5.0 * p2 * p2 + 7.0 * p2 * p2 * p2))
}

/// Contact constants of one pair type (link-link or vertex-vertex). Not to be
/// confused with [`ContactLaw`](super::params::ContactLaw), the params-file choice of
/// how the supplement's weight is read.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PairLaw {
    pub k: f64,
    pub p0: f64,
    /// 2 h_eff: the centre distance at which contact starts.
    pub reach: f64,
}

/// The Verlet list of candidate pairs and the state it was built from.
#[derive(Debug, Clone, Default)]
pub struct ContactList {
    /// Link pairs (global edge indices, first < second), sorted.
    pub links: Vec<(u32, u32)>,
    /// Vertex pairs (global vertex indices, first < second), sorted.
    pub verts: Vec<(u32, u32)>,
    /// Vertex positions at the last build.
    x_build: Vec<P3>,
    /// Number of rebuilds so far.
    pub builds: u64,
    /// Distance margin beyond the cutoff that the list was built with.
    pub skin: f64,
}

/// Per-edge lookups the pair loops need: which rod and which vertices an edge or
/// vertex index belongs to. Named for rods, apart from the [`crate::topology`]
/// module (linking numbers of curves), which it has nothing to do with.
#[derive(Debug, Clone)]
pub struct RodTopology {
    /// Rod of every edge and its local index.
    pub edge_rod: Vec<(u32, u32)>,
    /// First vertex of every edge (the second is +1).
    pub edge_v: Vec<u32>,
    /// Rod of every vertex and its local index.
    pub vert_rod: Vec<(u32, u32)>,
}

impl RodTopology {
    pub fn new(sys: &RodSystem) -> Self {
        let mut edge_rod = Vec::with_capacity(sys.n_edges());
        let mut edge_v = Vec::with_capacity(sys.n_edges());
        let mut vert_rod = Vec::with_capacity(sys.n_vertices());
        for (r, rod) in sys.rods.iter().enumerate() {
            for k in 0..rod.n - 1 {
                edge_rod.push((r as u32, k as u32));
                edge_v.push((rod.v0 + k) as u32);
            }
            for k in 0..rod.n {
                vert_rod.push((r as u32, k as u32));
            }
        }
        RodTopology {
            edge_rod,
            edge_v,
            vert_rod,
        }
    }

    /// First vertices `(a, c)` of links `i` and `j`, and the offset from the midpoint of
    /// link `j` to the midpoint of link `i`.
    #[inline]
    pub(crate) fn link_pair(&self, sys: &RodSystem, i: u32, j: u32) -> (usize, usize, P3) {
        let (a, c) = (
            self.edge_v[i as usize] as usize,
            self.edge_v[j as usize] as usize,
        );
        (
            a,
            c,
            0.5 * (sys.x[a] + sys.x[a + 1] - sys.x[c] - sys.x[c + 1]),
        )
    }
}

/// Link-link and vertex-vertex laws from the parameters.
pub(crate) fn laws(p: &Params) -> (PairLaw, PairLaw) {
    (
        PairLaw {
            k: p.k,
            p0: p.p0,
            reach: 2.0 * p.heff_link * p.h,
        },
        PairLaw {
            k: p.k,
            p0: p.p0,
            reach: 2.0 * p.heff_vertex * p.h,
        },
    )
}

/// Pairs of items (given by position) closer than `cut`, excluding pairs the filter
/// rejects, sorted by (i, j). A dense cell grid over the bounding box filled by a
/// counting sort: O(N) (cells are enlarged if the box is so sparse that the grid
/// would hold more than a few cells per item).
fn close_pairs(pos: &[P3], cut: f64, keep: impl Fn(usize, usize) -> bool) -> Vec<(u32, u32)> {
    if pos.is_empty() {
        return Vec::new();
    }
    let (mut lo, mut hi) = (pos[0], pos[0]);
    for p in pos {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let mut c = cut;
    let dims = |c: f64| -> [usize; 3] {
        [
            ((hi.x - lo.x) / c).floor() as usize + 1,
            ((hi.y - lo.y) / c).floor() as usize + 1,
            ((hi.z - lo.z) / c).floor() as usize + 1,
        ]
    };
    let mut d = dims(c);
    let budget = 4 * pos.len() + 1024;
    while d[0] * d[1] * d[2] > budget {
        c *= 1.25;
        d = dims(c);
    }
    let cell_of = |p: &P3| -> [usize; 3] {
        [
            (((p.x - lo.x) / c) as usize).min(d[0] - 1),
            (((p.y - lo.y) / c) as usize).min(d[1] - 1),
            (((p.z - lo.z) / c) as usize).min(d[2] - 1),
        ]
    };
    let lin = |q: [usize; 3]| (q[2] * d[1] + q[1]) * d[0] + q[0];
    let ncell = d[0] * d[1] * d[2];
    let mut start = vec![0u32; ncell + 1];
    let cells: Vec<[usize; 3]> = pos.iter().map(cell_of).collect();
    for q in &cells {
        start[lin(*q) + 1] += 1;
    }
    for k in 0..ncell {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; pos.len()];
    for (i, q) in cells.iter().enumerate() {
        let l = lin(*q);
        order[fill[l] as usize] = i as u32;
        fill[l] += 1;
    }
    let cut2 = cut * cut;
    let mut out = Vec::new();
    let mut row: Vec<u32> = Vec::new();
    for (i, p) in pos.iter().enumerate() {
        let q = cells[i];
        row.clear();
        for z in q[2].saturating_sub(1)..=(q[2] + 1).min(d[2] - 1) {
            for y in q[1].saturating_sub(1)..=(q[1] + 1).min(d[1] - 1) {
                let x0 = q[0].saturating_sub(1);
                let x1 = (q[0] + 1).min(d[0] - 1);
                // Cells x0..=x1 of this row are contiguous in `order`.
                let a = start[lin([x0, y, z])] as usize;
                let b = start[lin([x1, y, z]) + 1] as usize;
                for &j in &order[a..b] {
                    let ju = j as usize;
                    if ju > i && (pos[ju] - p).norm_squared() < cut2 && keep(i, ju) {
                        row.push(j);
                    }
                }
            }
        }
        row.sort_unstable();
        out.extend(row.iter().map(|&j| (i as u32, j)));
    }
    out
}

impl ContactList {
    /// Whether the list must be rebuilt before a step of length `dt`. Every vertex must
    /// satisfy (distance moved since the build) + (its speed) dt <= 3/8 skin: then, as
    /// long as no vertex moves more than its start-of-step speed allows within the
    /// step, any pair that can come within the cutoff during the step, and any pair
    /// within the cutoff plus the 1/4-skin margin of the substep estimate, was within
    /// cutoff + skin at the build and is in the list. (Runs that write checkpoints also
    /// rebuild at every checkpoint, so a resumed run rebuilds at exactly the same steps
    /// as the run it continues.)
    pub(crate) fn needs_rebuild(&self, sys: &RodSystem, dt: f64) -> bool {
        if self.x_build.len() != sys.n_vertices() {
            return true;
        }
        let lim = 0.375 * self.skin;
        sys.x
            .iter()
            .zip(&self.x_build)
            .zip(&sys.v)
            .any(|((a, b), v)| (a - b).norm() + v.norm() * dt > lim)
    }

    /// Make the next check rebuild the list.
    pub(crate) fn invalidate(&mut self) {
        self.x_build.clear();
    }

    /// Rebuild all candidate pairs with distance below cutoff + skin.
    pub fn build(&mut self, sys: &RodSystem, topo: &RodTopology, p: &Params) {
        let (ll, vv) = laws(p);
        let skin = p.skin * p.h;
        let ex = p.exclude_neighbours as i64;
        let mids: Vec<P3> = topo
            .edge_v
            .iter()
            .map(|&v| 0.5 * (sys.x[v as usize] + sys.x[v as usize + 1]))
            .collect();
        self.links = close_pairs(&mids, ll.reach + skin, |i, j| {
            let (ri, ki) = topo.edge_rod[i];
            let (rj, kj) = topo.edge_rod[j];
            ri != rj || (ki as i64 - kj as i64).abs() > ex
        });
        self.verts = match p.contact_law {
            Law::Supplement | Law::AuthorsFast => close_pairs(&sys.x, vv.reach + skin, |i, j| {
                let (ri, ki) = topo.vert_rod[i];
                let (rj, kj) = topo.vert_rod[j];
                ri != rj || (ki as i64 - kj as i64).abs() > ex
            }),
            Law::Authors => Vec::new(),
        };
        self.x_build = sys.x.clone();
        self.skin = skin;
        self.builds += 1;
    }
}

/// Tangent at vertex `a` as a central difference (x_{a+1} - x_{a-1}) / 2, one side at a
/// worm's end: for straight, equal links its length is the vertex's Voronoi length.
fn vertex_tangent(sys: &RodSystem, topo: &RodTopology, a: usize) -> P3 {
    let (r, k) = topo.vert_rod[a];
    let n = sys.rods[r as usize].n;
    let prev = if k > 0 { a - 1 } else { a };
    let next = if (k as usize) + 1 < n { a + 1 } else { a };
    (sys.x[next] - sys.x[prev]) * 0.5
}

/// Output of one contact evaluation.
#[derive(Debug, Clone, Copy, Default)]
pub struct ContactReport {
    /// Contact energy sum 2 h_eff w V(p).
    pub energy: f64,
    /// Largest p over all active pairs (0 if none).
    pub max_p: f64,
    /// Number of pairs with p > 0.
    pub active: usize,
    /// Smallest link-midpoint distance among candidate links (infinity if none).
    pub min_link_distance: f64,
}

/// Add contact forces to `f`. Only pairs inside the cutoff contribute, in sorted order.
pub fn contact_forces(
    sys: &RodSystem,
    topo: &RodTopology,
    list: &ContactList,
    p: &Params,
    f: &mut [P3],
) -> ContactReport {
    let (ll, vv) = laws(p);
    let mut rep = ContactReport {
        min_link_distance: f64::INFINITY,
        ..Default::default()
    };
    for &(i, j) in &list.links {
        let (a, c, r) = topo.link_pair(sys, i, j);
        let d = r.norm();
        rep.min_link_distance = rep.min_link_distance.min(d);
        if d >= ll.reach {
            continue;
        }
        let pp = 1.0 - d / ll.reach;
        let w = match p.contact_law {
            Law::Supplement => sys.rest_len[i as usize] * sys.rest_len[j as usize],
            Law::Authors | Law::AuthorsFast => (sys.x[a + 1] - sys.x[a])
                .dot(&(sys.x[c + 1] - sys.x[c]))
                .abs(),
        };
        rep.energy += ll.reach * w * potential(ll.k, ll.p0, pp);
        rep.max_p = rep.max_p.max(pp);
        rep.active += 1;
        let g = r * (0.5 * w * potential_d1(ll.k, ll.p0, pp) / d.max(1e-300));
        f[a] += g;
        f[a + 1] += g;
        f[c] -= g;
        f[c + 1] -= g;
    }
    for &(a, b) in &list.verts {
        let (a, b) = (a as usize, b as usize);
        let r = sys.x[a] - sys.x[b];
        let d = r.norm();
        if d >= vv.reach {
            continue;
        }
        let pp = 1.0 - d / vv.reach;
        let w = match p.contact_law {
            Law::AuthorsFast => vertex_tangent(sys, topo, a)
                .dot(&vertex_tangent(sys, topo, b))
                .abs(),
            _ => sys.voronoi[a] * sys.voronoi[b],
        };
        rep.energy += vv.reach * w * potential(vv.k, vv.p0, pp);
        rep.max_p = rep.max_p.max(pp);
        rep.active += 1;
        let g = r * (w * potential_d1(vv.k, vv.p0, pp) / d.max(1e-300));
        f[a] += g;
        f[b] -= g;
    }
    rep
}

/// Upper bound on omega^2 of the contact springs over the coming step of length `dt`:
/// Gershgorin row sums of M^-1 K over pairs that are, or at their current approach
/// speed will be, within the cutoff plus `margin`, with the stiffness evaluated at the
/// overlap they would reach.
pub(crate) fn contact_omega2(
    sys: &RodSystem,
    topo: &RodTopology,
    list: &ContactList,
    p: &Params,
    margin: f64,
    dt: f64,
    scratch: &mut Vec<f64>,
) -> f64 {
    let (ll, vv) = laws(p);
    scratch.clear();
    scratch.resize(sys.n_vertices(), 0.0);
    let mut any = false;
    for &(i, j) in &list.links {
        let (a, c, r) = topo.link_pair(sys, i, j);
        let d = r.norm();
        // Distance this pair can close within the step at its current approach speed.
        let dv = 0.5 * (sys.v[a] + sys.v[a + 1] - sys.v[c] - sys.v[c + 1]);
        let closing = (-dv.dot(&r) / d.max(1e-12)).max(0.0) * dt;
        if d - closing >= ll.reach + margin {
            continue;
        }
        let pp = 1.0 - (d - closing) / ll.reach;
        let (w, extra) = match p.contact_law {
            Law::Supplement => (sys.rest_len[i as usize] * sys.rest_len[j as usize], 0.0),
            // |e_i . e_j| <= |e_i| |e_j|; its dependence on the link directions adds a
            // stiffness of order max |e| V'(p).
            Law::Authors | Law::AuthorsFast => {
                let (li, lj) = (
                    (sys.x[a + 1] - sys.x[a]).norm(),
                    (sys.x[c + 1] - sys.x[c]).norm(),
                );
                (li * lj, li.max(lj) * potential_d1(ll.k, ll.p0, pp))
            }
        };
        // dF/dd = w V''(p) / (2 h_eff); plus the transverse geometric term |F| / d.
        let kk = w * potential_d2(ll.k, ll.p0, pp) / ll.reach
            + w * potential_d1(ll.k, ll.p0, pp) / d.max(1e-12)
            + extra;
        for v in [a, a + 1, c, c + 1] {
            scratch[v] += kk;
        }
        any = true;
    }
    for &(a, b) in &list.verts {
        let (a, b) = (a as usize, b as usize);
        let r = sys.x[a] - sys.x[b];
        let d = r.norm();
        let closing = (-(sys.v[a] - sys.v[b]).dot(&r) / d.max(1e-12)).max(0.0) * dt;
        if d - closing >= vv.reach + margin {
            continue;
        }
        let pp = 1.0 - (d - closing) / vv.reach;
        let (w, extra) = match p.contact_law {
            // |d_a . d_b| <= |d_a| |d_b|, plus the direction dependence's stiffness, as
            // for the authors' link term.
            Law::AuthorsFast => {
                let (ta, tb) = (
                    vertex_tangent(sys, topo, a).norm(),
                    vertex_tangent(sys, topo, b).norm(),
                );
                (ta * tb, ta.max(tb) * potential_d1(vv.k, vv.p0, pp))
            }
            _ => (sys.voronoi[a] * sys.voronoi[b], 0.0),
        };
        let kk = w * potential_d2(vv.k, vv.p0, pp) / vv.reach
            + w * potential_d1(vv.k, vv.p0, pp) / d.max(1e-12)
            + extra;
        scratch[a] += 2.0 * kk;
        scratch[b] += 2.0 * kk;
        any = true;
    }
    if !any {
        return 0.0;
    }
    scratch
        .iter()
        .zip(&sys.mass)
        .map(|(k, m)| k / m)
        .fold(0.0, f64::max)
}

/// A touching link pair and its friction coefficient zeta A w / |r|^2.
#[derive(Debug, Clone, Copy)]
pub struct FrictionPair {
    pub a: usize,
    pub c: usize,
    pub coef: f64,
    /// Coefficient of the twist friction torque zeta_tw J w / |r|^4 (c_tw = 4).
    pub coef_tw: f64,
    pub edge_i: usize,
    pub edge_j: usize,
}

/// Touching link pairs (p > 0 at the link-link reach) with their friction coefficients.
pub fn friction_pairs(
    sys: &RodSystem,
    topo: &RodTopology,
    list: &ContactList,
    p: &Params,
    out: &mut Vec<FrictionPair>,
) {
    out.clear();
    if !p.friction || (p.zeta == 0.0 && p.zeta_tw == 0.0) {
        return;
    }
    let (ll, _) = laws(p);
    let za = p.zeta * p.area();
    let zj = p.zeta_tw * p.inertia_j();
    for &(i, j) in &list.links {
        let (a, c, r) = topo.link_pair(sys, i, j);
        let d2 = r.norm_squared();
        if d2 >= ll.reach * ll.reach {
            continue;
        }
        let w = sys.rest_len[i as usize] * sys.rest_len[j as usize];
        out.push(FrictionPair {
            a,
            c,
            coef: za * w / d2.max(1e-300),
            coef_tw: zj * w / (d2 * d2).max(1e-300),
            edge_i: i as usize,
            edge_j: j as usize,
        });
    }
}

/// A vertex pair coupled by translational friction, with coefficient
/// zeta A ds_a ds_b / |x_a - x_b|^2 (`friction_pairs = "vertices"`).
#[derive(Debug, Clone, Copy)]
pub struct VertexFrictionPair {
    pub a: usize,
    pub b: usize,
    pub coef: f64,
}

/// Line element of vertex `v` for the vertex-pair friction: its Voronoi length, or the
/// whole adjacent link at a free end (twice the half-link), as in the authors' code.
fn friction_ds(sys: &RodSystem, topo: &RodTopology, v: usize) -> f64 {
    let (r, k) = topo.vert_rod[v];
    let n = sys.rods[r as usize].n;
    if k == 0 || k as usize + 1 == n {
        2.0 * sys.voronoi[v]
    } else {
        sys.voronoi[v]
    }
}

/// The vertex pairs of the translational friction, from the touching link pairs
/// `links` (as [`friction_pairs`] returns them): a vertex pair (a, b) is coupled when
/// some link adjacent to a touches some link adjacent to b. Each pair appears once
/// however many touching link pairs it comes from (an OR mask, not a sum), pairs on one
/// worm within `exclude_neighbours` vertices are skipped like the contact pairs, and
/// the output is sorted by (a, b), so the friction sums run in a fixed order. O(P log P)
/// in the number P of touching link pairs. `cand` is scratch.
pub fn vertex_friction_pairs(
    sys: &RodSystem,
    topo: &RodTopology,
    p: &Params,
    links: &[FrictionPair],
    cand: &mut Vec<(u32, u32)>,
    out: &mut Vec<VertexFrictionPair>,
) {
    out.clear();
    cand.clear();
    if p.zeta == 0.0 {
        return;
    }
    let ex = p.exclude_neighbours as i64;
    for fp in links {
        for u in [fp.a, fp.a + 1] {
            for w in [fp.c, fp.c + 1] {
                let (ru, ku) = topo.vert_rod[u];
                let (rw, kw) = topo.vert_rod[w];
                if ru == rw && (ku as i64 - kw as i64).abs() <= ex {
                    continue;
                }
                let (a, b) = if u < w { (u, w) } else { (w, u) };
                cand.push((a as u32, b as u32));
            }
        }
    }
    cand.sort_unstable();
    cand.dedup();
    let za = p.zeta * p.area();
    for &(a, b) in cand.iter() {
        let (a, b) = (a as usize, b as usize);
        let d2 = (sys.x[a] - sys.x[b]).norm_squared();
        let w = friction_ds(sys, topo, a) * friction_ds(sys, topo, b);
        out.push(VertexFrictionPair {
            a,
            b,
            coef: za * w / d2.max(1e-300),
        });
    }
}

/// The supplement's twist friction torque density, zeta_tw J Theta(p)
/// r x (v(s) - v(sigma)) . d3(sigma) / |r|^4, on both links of every touching pair
/// (explicit: it is driven by translation, not by the twist rate).
pub fn twist_friction_torques(sys: &RodSystem, pairs: &[FrictionPair], tau: &mut [f64]) {
    for fp in pairs {
        let (a, c) = (fp.a, fp.c);
        let r = 0.5 * (sys.x[a] + sys.x[a + 1] - sys.x[c] - sys.x[c + 1]);
        let dv = 0.5 * (sys.v[a] + sys.v[a + 1] - sys.v[c] - sys.v[c + 1]);
        let rxv = r.cross(&dv);
        // Torque on link i uses d3 of link j and vice versa (r and dv both flip sign).
        tau[fp.edge_i] += fp.coef_tw * rxv.dot(&sys.t_ref[fp.edge_j]);
        tau[fp.edge_j] += fp.coef_tw * rxv.dot(&sys.t_ref[fp.edge_i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn potential_derivatives_match_finite_differences() {
        let (k, p0) = (3.0, 100.0);
        for &p in &[0.01, 0.1, 0.3, 0.6] {
            let e = 1e-6;
            let d1 = (potential(k, p0, p + e) - potential(k, p0, p - e)) / (2.0 * e);
            let d2 = (potential_d1(k, p0, p + e) - potential_d1(k, p0, p - e)) / (2.0 * e);
            assert!((d1 - potential_d1(k, p0, p)).abs() < 1e-6 * d1.abs());
            assert!((d2 - potential_d2(k, p0, p)).abs() < 1e-6 * d2.abs());
        }
        assert_eq!(potential(k, p0, -0.1), 0.0);
        assert_eq!(potential_d1(k, p0, 0.0), 0.0);
    }

    /// Net contact force on the first of two one-link rods, the second crossing it
    /// at `angle` (radians) a height 0.5 (inside the link reach 0.75) above it.
    fn crossing_force(law: crate::sim::params::ContactLaw, angle: f64) -> (P3, usize) {
        let mut p = Params::tangling();
        p.contact_law = law;
        let a = vec![P3::new(-0.3, 0.0, 1.0), P3::new(0.3, 0.0, 1.0)];
        let (c, s) = (angle.cos(), angle.sin());
        let b = vec![
            P3::new(-0.3 * c, -0.3 * s, 1.5),
            P3::new(0.3 * c, 0.3 * s, 1.5),
        ];
        let sys = RodSystem::with_params(&[(0, a), (1, b)], &p);
        let topo = RodTopology::new(&sys);
        let mut list = ContactList::default();
        list.build(&sys, &topo, &p);
        let mut f = vec![P3::zeros(); 4];
        let rep = contact_forces(&sys, &topo, &list, &p, &mut f);
        let net: P3 = f.iter().sum();
        assert!(net.norm() < 1e-9 * f[0].norm().max(1.0));
        (f[0] + f[1], rep.active)
    }

    #[test]
    fn the_authors_law_weights_link_pairs_by_their_alignment() {
        use crate::sim::params::ContactLaw::{Authors, Supplement};
        let (par, _) = crossing_force(Supplement, 0.0);
        assert!(
            par.z < 0.0 && par.x.abs() < 1e-9 && par.y.abs() < 1e-9,
            "{par}"
        );
        // Supplement: the same repulsion at any crossing angle.
        let (perp, _) = crossing_force(Supplement, std::f64::consts::FRAC_PI_2);
        assert!((perp - par).norm() < 1e-9 * par.norm());
        // Authors: full strength for parallel links, |cos phi| at angle phi, none at 90 deg.
        let (apar, _) = crossing_force(Authors, 0.0);
        assert!((apar - par).norm() < 1e-9 * par.norm());
        let (a60, _) = crossing_force(Authors, std::f64::consts::FRAC_PI_3);
        assert!((a60 - par * 0.5).norm() < 1e-9 * par.norm());
        let (aperp, active) = crossing_force(Authors, std::f64::consts::FRAC_PI_2);
        assert!(aperp.norm() < 1e-9 * par.norm() && active == 1);
    }

    /// The fast script's vertex term: two straight two-link rods (links 0.6) a height
    /// 0.4 apart (inside the vertex reach 0.45, h = 0.3) crossing at `angle` about their
    /// middle vertices. Returns the vertex-term force on the lower rod (authors-fast
    /// minus authors, whose link terms are the same) and the same from a brute-force
    /// sum over every vertex pair with weight Voronoi_a Voronoi_b |cos angle|.
    fn fast_vertex_force(angle: f64) -> (P3, P3) {
        use crate::sim::params::ContactLaw::{Authors, AuthorsFast};
        let a: Vec<P3> = (-1..=1)
            .map(|k| P3::new(0.6 * k as f64, 0.0, 1.0))
            .collect();
        let (c, s) = (angle.cos(), angle.sin());
        let b: Vec<P3> = (-1..=1)
            .map(|k| P3::new(0.6 * c * k as f64, 0.6 * s * k as f64, 1.4))
            .collect();
        let force = |law| {
            let mut p = Params::tangling();
            p.contact_law = law;
            let sys = RodSystem::with_params(&[(0, a.clone()), (1, b.clone())], &p);
            let topo = RodTopology::new(&sys);
            let mut list = ContactList::default();
            list.build(&sys, &topo, &p);
            let mut f = vec![P3::zeros(); 6];
            contact_forces(&sys, &topo, &list, &p, &mut f);
            (f[0] + f[1] + f[2], p, sys)
        };
        let (fast, p, sys) = force(AuthorsFast);
        let (links, _, _) = force(Authors);
        let reach = 2.0 * p.heff_vertex * p.h;
        let mut want = P3::zeros();
        for i in 0..3 {
            for j in 3..6 {
                let r = sys.x[i] - sys.x[j];
                let d = r.norm();
                if d < reach {
                    let w = sys.voronoi[i] * sys.voronoi[j] * c.abs();
                    want += r * (w * potential_d1(p.k, p.p0, 1.0 - d / reach) / d);
                }
            }
        }
        (fast - links, want)
    }

    #[test]
    fn the_fast_scripts_vertex_term_is_the_supplements_times_the_alignment() {
        let (par, want) = fast_vertex_force(0.0);
        assert!(par.z < 0.0 && want.z < 0.0, "{par} {want}");
        assert!((par - want).norm() < 1e-9 * want.norm(), "{par} {want}");
        let (a60, want60) = fast_vertex_force(std::f64::consts::FRAC_PI_3);
        assert!(
            (a60 - want60).norm() < 1e-9 * want60.norm(),
            "{a60} {want60}"
        );
        // Only the middle pair is in reach at 60 deg, at half the parallel middle pair's
        // weight (the ends are 0.72 apart).
        assert!(want60.norm() > 0.0 && want60.norm() < par.norm());
        let (a90, _) = fast_vertex_force(std::f64::consts::FRAC_PI_2);
        assert!(a90.norm() < 1e-9 * par.norm(), "{a90}");
    }

    #[test]
    fn the_authors_law_has_no_vertex_pairs_and_neighbours_two_apart_interact() {
        // A worm folded back on itself: links 0 and 2 (midpoints 0.6 apart) interact.
        let pts = vec![
            P3::new(0.0, 0.0, 1.0),
            P3::new(0.6, 0.0, 1.0),
            P3::new(0.6, 0.6, 1.0),
            P3::new(0.0, 0.6, 1.0),
        ];
        for law in [
            crate::sim::params::ContactLaw::Supplement,
            crate::sim::params::ContactLaw::Authors,
        ] {
            let mut p = Params::tangling();
            p.contact_law = law;
            let sys = RodSystem::with_params(&[(0, pts.clone())], &p);
            let topo = RodTopology::new(&sys);
            let mut list = ContactList::default();
            list.build(&sys, &topo, &p);
            assert_eq!(list.links, vec![(0, 2)]);
            assert_eq!(
                list.verts.is_empty(),
                law == crate::sim::params::ContactLaw::Authors
            );
        }
    }

    #[test]
    fn cell_list_finds_exactly_the_brute_force_pairs() {
        let mut rng = crate::util::rng_for(11, 0);
        use rand::Rng;
        let pos: Vec<P3> = (0..600)
            .map(|_| {
                P3::new(
                    rng.gen::<f64>() * 10.0,
                    rng.gen::<f64>() * 10.0,
                    rng.gen::<f64>() * 3.0,
                )
            })
            .collect();
        let got = close_pairs(&pos, 0.9, |i, j| (i + j) % 7 != 0);
        let mut want = Vec::new();
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                if (pos[i] - pos[j]).norm() < 0.9 && (i + j) % 7 != 0 {
                    want.push((i as u32, j as u32));
                }
            }
        }
        assert_eq!(got, want);
        assert!(want.len() > 100);
    }
}

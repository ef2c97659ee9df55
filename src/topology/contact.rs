//! Contact link, tangle graph and their summaries (supplement "Contact link", Fig. 2E,F).
//!
//! Conventions (supplement eqs. for cLk, A, T_c and `<d>`):
//! - two worms are in contact at tube radius r when their centrelines come closer than 2r
//!   (strictly: `min_distance < 2 r`);
//! - contact link `C_ij = cLk_ij = |Lk_ij|` for worms in contact, 0 otherwise; `C_ii = 0`;
//! - tangle graph adjacency `A_ij = 1` when `C_ij >= 1/2` (exact comparison, no tolerance);
//! - total contact link per worm `T_c = (1/N) sum_{i,j} C_ij` over both orders of each pair,
//!   i.e. `(2/N) sum_{i<j} C_ij`, and mean degree `<d> = (1/N) sum_{i,j} A_ij`.
//!
//! Everything here reads a [`PairTable`], so one set of linking numbers serves every radius.

use crate::error::{Error, Result};
use crate::topology::pairs::PairTable;
use ndarray::Array2;

/// Contact and tangle-graph statistics of a tangle at one contact radius.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ContactSummary {
    /// Tube radius r: worms touch when their centrelines are closer than 2r.
    pub contact_radius: f64,
    pub n_worms: usize,
    /// T_c = (1/N) sum_{i,j} C_ij.
    pub total_contact_link_per_worm: f64,
    /// `<d>` = (1/N) sum_{i,j} A_ij.
    pub mean_degree: f64,
    /// Row sums sum_j C_ij (their mean is T_c).
    pub contact_link_per_worm: Vec<f64>,
    /// Tangle-graph degree of each worm (their mean is `<d>`).
    pub degree: Vec<usize>,
    /// Number of other worms each worm touches, whatever the link.
    pub contact_degree: Vec<usize>,
    /// Every touching pair (i < j) with its contact link cLk_ij (which may be ~0).
    pub contacts: Vec<(usize, usize, f64)>,
    /// Tangle-graph edges (i < j, cLk_ij) with cLk_ij >= 1/2.
    pub edges: Vec<(usize, usize, f64)>,
    /// cLk of every pair with cLk > 0, one value per unordered pair (histogram of Fig. 2E).
    pub pair_contact_links: Vec<f64>,
    /// Connected component of each worm in the tangle graph, numbered 0.. in order of each
    /// component's lowest worm index (isolated worms are components of their own). The
    /// supplement reads T_c > 2 as a connected, percolating tangle; this says whether it is.
    pub component: Vec<usize>,
    /// Number of connected components of the tangle graph.
    pub n_components: usize,
    /// Worm count of the largest component.
    pub largest_component: usize,
}

/// One point of T_c and `<d>` against the contact radius (Fig. 2F).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SweepPoint {
    pub contact_radius: f64,
    pub total_contact_link_per_worm: f64,
    pub mean_degree: f64,
}

fn check_radius(table: &PairTable, r: f64) -> Result<()> {
    if !(r.is_finite() && r >= 0.0) {
        return Err(Error::Invalid(format!(
            "contact radius {r} is not a finite non-negative number"
        )));
    }
    if !table.covers(r) {
        return Err(Error::Invalid(format!(
            "contact radius {r} exceeds the radius {} the pair table was built for; \
             build it with max_contact_radius >= {r}",
            table.max_contact_radius
        )));
    }
    Ok(())
}

/// Contact link cLk of one pair from its linking number and minimum distance.
#[inline]
pub fn contact_link(linking: f64, min_distance: f64, contact_radius: f64) -> f64 {
    if min_distance < 2.0 * contact_radius {
        linking.abs()
    } else {
        0.0
    }
}

/// Contact statistics at radius `r`. Errors when `r` is beyond what `table` covers.
pub fn contact_summary(table: &PairTable, r: f64) -> Result<ContactSummary> {
    check_radius(table, r)?;
    let n = table.n_worms;
    let mut per_worm = vec![0.0; n];
    let mut degree = vec![0usize; n];
    let mut contact_degree = vec![0usize; n];
    let mut contacts = Vec::new();
    let mut edges = Vec::new();
    let mut pair_contact_links = Vec::new();
    let mut sum_c = 0.0;
    let mut sum_a = 0usize;
    for rec in &table.records {
        if rec.min_distance >= 2.0 * r {
            continue;
        }
        let c = rec.linking.abs();
        contacts.push((rec.i, rec.j, c));
        contact_degree[rec.i] += 1;
        contact_degree[rec.j] += 1;
        per_worm[rec.i] += c;
        per_worm[rec.j] += c;
        sum_c += c;
        if c > 0.0 {
            pair_contact_links.push(c);
        }
        if c >= 0.5 {
            edges.push((rec.i, rec.j, c));
            degree[rec.i] += 1;
            degree[rec.j] += 1;
            sum_a += 1;
        }
    }
    let (component, n_components, largest_component) = components(n, &edges);
    let nf = n.max(1) as f64;
    Ok(ContactSummary {
        contact_radius: r,
        n_worms: n,
        total_contact_link_per_worm: 2.0 * sum_c / nf,
        mean_degree: 2.0 * sum_a as f64 / nf,
        contact_link_per_worm: per_worm,
        degree,
        contact_degree,
        contacts,
        edges,
        pair_contact_links,
        component,
        n_components,
        largest_component,
    })
}

/// Connected components by union-find over the edge list: (labels, count, largest size).
pub(crate) fn components(n: usize, edges: &[(usize, usize, f64)]) -> (Vec<usize>, usize, usize) {
    let mut uf = crate::util::UnionFind::new(n);
    for &(i, j, _) in edges {
        uf.union(i, j);
    }
    let (component, sizes) = uf.labels();
    let largest = sizes.iter().copied().max().unwrap_or(0);
    (component, sizes.len(), largest)
}

/// T_c and `<d>` at each radius, all from the same pair table (Fig. 2F).
pub fn radius_sweep(table: &PairTable, radii: &[f64]) -> Result<Vec<SweepPoint>> {
    for &r in radii {
        check_radius(table, r)?;
    }
    let nf = table.n_worms.max(1) as f64;
    Ok(radii
        .iter()
        .map(|&r| {
            let (mut sum_c, mut sum_a) = (0.0, 0usize);
            for rec in &table.records {
                let c = contact_link(rec.linking, rec.min_distance, r);
                sum_c += c;
                sum_a += (c >= 0.5) as usize;
            }
            SweepPoint {
                contact_radius: r,
                total_contact_link_per_worm: 2.0 * sum_c / nf,
                mean_degree: 2.0 * sum_a as f64 / nf,
            }
        })
        .collect())
}

/// `count` radii evenly spaced from `start` to `stop` inclusive (one radius when `count` is 1).
pub fn radius_range(start: f64, stop: f64, count: usize) -> Vec<f64> {
    match count {
        0 => Vec::new(),
        1 => vec![start],
        _ => (0..count)
            .map(|k| start + (stop - start) * k as f64 / (count - 1) as f64)
            .collect(),
    }
}

fn require_all_pairs(table: &PairTable, what: &str) -> Result<()> {
    if table.all_pairs {
        Ok(())
    } else {
        Err(Error::Invalid(format!(
            "the dense {what} matrix needs a pair table built with all_pairs \
             (this one holds only pairs in contact)"
        )))
    }
}

fn dense(table: &PairTable, value: impl Fn(&crate::topology::PairRecord) -> f64) -> Array2<f64> {
    let n = table.n_worms;
    let mut m = Array2::zeros((n, n));
    for rec in &table.records {
        let v = value(rec);
        m[[rec.i, rec.j]] = v;
        m[[rec.j, rec.i]] = v;
    }
    m
}

/// Dense symmetric matrix of Lk_ij (diagonal 0). Needs an all-pairs table. N x N memory:
/// meant for tangles of a few hundred worms.
pub fn linking_matrix(table: &PairTable) -> Result<Array2<f64>> {
    require_all_pairs(table, "linking")?;
    Ok(dense(table, |r| r.linking))
}

/// Dense symmetric matrix of minimum centreline distances (diagonal 0). Needs an all-pairs
/// table.
pub fn min_distance_matrix(table: &PairTable) -> Result<Array2<f64>> {
    require_all_pairs(table, "minimum distance")?;
    Ok(dense(table, |r| r.min_distance))
}

/// Dense contact link matrix C_ij at radius `r` (diagonal 0). Works from a contact-only table
/// too, since pairs it omits are not in contact.
pub fn contact_link_matrix(table: &PairTable, r: f64) -> Result<Array2<f64>> {
    check_radius(table, r)?;
    Ok(dense(table, |rec| {
        contact_link(rec.linking, rec.min_distance, r)
    }))
}

/// Dense 0/1 contact matrix (min distance < 2r) at radius `r`, diagonal 0.
pub fn contact_matrix(table: &PairTable, r: f64) -> Result<Array2<f64>> {
    check_radius(table, r)?;
    Ok(dense(table, |rec| {
        (rec.min_distance < 2.0 * r) as u8 as f64
    }))
}

/// Dense tangle-graph adjacency A_ij (cLk_ij >= 1/2) at radius `r`, diagonal 0.
pub fn adjacency_matrix(table: &PairTable, r: f64) -> Result<Array2<f64>> {
    check_radius(table, r)?;
    Ok(dense(table, |rec| {
        (contact_link(rec.linking, rec.min_distance, r) >= 0.5) as u8 as f64
    }))
}

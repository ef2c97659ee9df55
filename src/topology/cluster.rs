//! The largest cluster of touching worms: "the largest cluster of touching worms ...
//! is used as the initial condition for the high speed simulations" (SI, Fig. 4D/E).
//!
//! Clusters are the connected components of the contact graph (an edge wherever two
//! centrelines come closer than 2r, whatever their link), not of the tangle graph
//! (cLk >= 1/2): a worm lying on a tangle without linking it is still part of the
//! pile the authors carried over.

use crate::error::{Error, Result};
use crate::tangle::Tangle;
use crate::topology::{contact, pairs};

/// What [`largest_cluster`] kept.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClusterReport {
    pub contact_radius: f64,
    pub n_worms_in: usize,
    pub n_clusters: usize,
    /// Indices into the input's worms, ascending.
    pub kept: Vec<usize>,
    /// Size of every cluster, largest first.
    pub cluster_sizes: Vec<usize>,
}

/// The worms of the largest contact cluster of `tangle` at contact radius `r` (touch
/// when closer than 2r), in their input order with their ids, radius and units; the
/// provenance records the extraction. Of clusters of equal size the one holding the
/// lowest worm index is taken, so the choice is deterministic.
pub fn largest_cluster(tangle: &Tangle, r: f64) -> Result<(Tangle, ClusterReport)> {
    if tangle.worms().is_empty() {
        return Err(Error::Invalid(
            "the tangle has no worms: nothing to extract".into(),
        ));
    }
    let table = pairs::pair_table(tangle, r, pairs::PairTableOptions::default())?;
    let s = contact::contact_summary(&table, r)?;
    let (label, n, _) = contact::components(tangle.worms().len(), &s.contacts);
    let mut sizes = vec![0usize; n];
    for &l in &label {
        sizes[l] += 1;
    }
    // Labels follow the lowest worm index, so the first maximum is the tie-break.
    let best = (0..n).fold(0, |b, c| if sizes[c] > sizes[b] { c } else { b });
    let kept: Vec<usize> = (0..label.len()).filter(|&i| label[i] == best).collect();
    let mut out = tangle
        .clone()
        .with_worms(kept.iter().map(|&i| tangle.worms()[i].clone()).collect())?;
    let mut sorted = sizes.clone();
    sorted.sort_unstable_by(|a, b| b.cmp(a));
    let report = ClusterReport {
        contact_radius: r,
        n_worms_in: tangle.worms().len(),
        n_clusters: n,
        kept,
        cluster_sizes: sorted,
    };
    out.provenance.insert(
        "largest_cluster".into(),
        serde_json::json!({
            "contact_radius": r,
            "worms_in": report.n_worms_in,
            "worms_kept": report.kept.len(),
            "clusters": report.n_clusters,
        }),
    );
    Ok((out, report))
}

//! The figures of `analyze` (and of `reconstruct`, which runs it): pair matrices,
//! the tangle graph, T_c against tube radius, the contact-link histogram, the field
//! correlations and the tangle coloured by strain and chirality.

use super::correlation::{correlation_figure, Reading};
use super::graph::{tangle_graph, GraphData};
use super::matrix::{contact_link_matrix, contact_matrix, radius_text};
use super::projection::{tangle_views, Coloring, Scale};
use super::{histogram, line_chart};
use crate::analysis::Analysis;
use crate::error::Result;
use crate::topology;
use crate::Tangle;
use std::path::{Path, PathBuf};

fn rows(m: &ndarray::Array2<f64>) -> Vec<Vec<f64>> {
    m.rows().into_iter().map(|r| r.to_vec()).collect()
}

/// Draw every figure of `a` into `dir`; returns the files written.
pub(crate) fn write_figures(a: &Analysis, tangle: &Tangle, dir: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let mut out = |name: &str| {
        let p = dir.join(name);
        written.push(p.clone());
        p
    };
    let r = a.contact_radius;
    let h = a.worm_radius;
    let units = tangle.units().to_string();
    if a.dense() {
        let contact = topology::contact_matrix(&a.table, r)?;
        let clk = topology::contact_link_matrix(&a.table, r)?;
        contact_matrix(&out("contact_matrix.png"), &rows(&contact), r, h, &units)?;
        contact_link_matrix(&out("contact_link_matrix.png"), &rows(&clk), r, h, &units)?;
    }
    let sweep_tc: Vec<(f64, f64)> = a
        .sweep
        .iter()
        .map(|s| (s.contact_radius / h, s.total_contact_link_per_worm))
        .collect();
    let sweep_d: Vec<(f64, f64)> = a
        .sweep
        .iter()
        .map(|s| (s.contact_radius / h, s.mean_degree))
        .collect();
    line_chart(
        &out("contact_link_vs_radius.png"),
        &format!(
            "Contact link against tube radius (h = {} {units})",
            super::short_number(h)
        ),
        "tube radius r / h",
        "T_c (contact link per worm), <d> (edges per worm)",
        &[
            ("total contact link per worm T_c".into(), sweep_tc),
            ("mean degree <d>".into(), sweep_d),
        ],
    )?;
    histogram(
        &out("contact_link_histogram.png"),
        &format!(
            "Contact link of the {} pairs in contact, {}",
            a.contact.pair_contact_links.len(),
            radius_text(r, h, &units)
        ),
        "pair contact link cLk = |Lk|",
        &a.contact.pair_contact_links,
        0.1,
    )?;
    let centroids: Vec<(f64, f64)> = tangle
        .worms()
        .iter()
        .map(|w| {
            let n = w.points.len().max(1) as f64;
            let s = w.points.iter().fold(crate::P3::zeros(), |acc, p| acc + p);
            (s.x / n, s.y / n)
        })
        .collect();
    tangle_graph(
        &out("tangle_graph.png"),
        &GraphData {
            labels: tangle.worms().iter().map(|w| w.id.to_string()).collect(),
            centroids,
            edges: &a.contact.edges,
            component: &a.contact.component,
            title: format!(
                "Tangle graph at {}: {} edges (cLk >= 1/2), <d> = {:.2}, {} component(s)",
                radius_text(r, h, &units),
                a.contact.edges.len(),
                a.contact.mean_degree,
                a.contact.n_components
            ),
        },
    )?;
    correlation_figure(
        &out("strain_correlation.png"),
        "Bending strain correlation",
        &a.correlations.strain,
        &a.strain_fit,
        Reading::EffectiveRadius,
        h,
        &units,
    )?;
    correlation_figure(
        &out("chirality_correlation.png"),
        "Chirality correlation",
        &a.correlations.chirality,
        &a.chirality_fit,
        Reading::FirstCrossing(a.chirality_decorrelation_distance),
        h,
        &units,
    )?;
    let field_tangle = a.fields_tangle(tangle)?;
    let strain_scale = Scale::robust(a.fields.strain.iter().flatten().copied(), false);
    tangle_views(
        &out("tangle_strain.png"),
        "Bending strain kappa h (colour: 2nd to 98th percentile)",
        &field_tangle,
        Coloring::Field {
            values: &a.fields.strain,
            scale: strain_scale,
            label: "strain kappa h",
        },
    )?;
    let chi_scale = Scale::robust(a.fields.chirality.iter().flatten().copied(), true);
    let chi_label = format!("chi (1/{units}^3)");
    tangle_views(
        &out("tangle_chirality.png"),
        "Chirality chi = kappa^2 tau (colour: 98th percentile of |chi|)",
        &field_tangle,
        Coloring::Field {
            values: &a.fields.chirality,
            scale: chi_scale,
            label: &chi_label,
        },
    )?;
    Ok(written)
}

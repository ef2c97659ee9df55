//! Writing an [`Analysis`]: `analysis.json`, CSV copies of every matrix and curve, and
//! the report figures. Large tangles get sparse pair lists instead of N x N matrices,
//! and the JSON says so, so that 10 000 worms do not produce a gigabyte of zeros.

use super::Analysis;
use crate::error::Result;
use crate::geometry::correlation::CorrelationBin;
use crate::io::{write_csv, write_json};
use crate::topology;
use crate::topology::output::{write_matrix_csv, write_pairs_csv, write_sweep_csv};
use crate::Tangle;
use ndarray::Array2;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Write every output of `a` into `dir` (created if needed); returns the files written.
pub fn write_outputs(a: &Analysis, tangle: &Tangle, dir: &Path) -> Result<Vec<PathBuf>> {
    crate::io::ensure_dir(dir)?;
    let mut written = Vec::new();
    let mut out = |name: &str| {
        let p = dir.join(name);
        written.push(p.clone());
        p
    };
    let r = a.contact_radius;

    // Matrices: dense when every pair was computed, else a sparse pair list.
    let matrices: Value = if a.dense() {
        let lk = topology::linking_matrix(&a.table)?;
        let dist = topology::min_distance_matrix(&a.table)?;
        let clk = topology::contact_link_matrix(&a.table, r)?;
        let contact = topology::contact_matrix(&a.table, r)?;
        write_matrix_csv(&out("linking_matrix.csv"), &lk)?;
        write_matrix_csv(&out("min_distance_matrix.csv"), &dist)?;
        write_matrix_csv(&out("contact_link_matrix.csv"), &clk)?;
        write_matrix_csv(&out("contact_matrix.csv"), &contact)?;
        json!({
            "matrix_format": "dense",
            "linking_matrix": rows(&lk),
            "min_distance_matrix": rows(&dist),
            "contact_link_matrix": rows(&clk),
        })
    } else {
        let pairs = out("pairs.csv");
        write_pairs_csv(&pairs, &a.table, r)?;
        let sparse = json!({
            "format": "sparse",
            "file": "pairs.csv",
            "columns": ["i", "j", "linking", "min_distance", "in_contact", "contact_link"],
            "pairs": a.table.records.len(),
            "note": format!("only pairs with minimum distance < 2 x {:.4} (the largest contact radius) are listed; all other pairs have no contact", a.table.max_contact_radius),
        });
        json!({
            "matrix_format": "sparse",
            "linking_matrix": sparse,
            "min_distance_matrix": sparse,
            "contact_link_matrix": sparse,
        })
    };

    write_sweep_csv(&out("radius_sweep.csv"), &a.sweep, Some(a.worm_radius))?;
    write_correlation_csv(&out("strain_correlation.csv"), &a.correlations.strain)?;
    write_correlation_csv(&out("chirality_correlation.csv"), &a.correlations.chirality)?;
    write_edges_csv(&out("tangle_graph_edges.csv"), &a.contact.edges)?;
    write_per_worm_csv(&out("per_worm.csv"), a, tangle)?;

    let figures = crate::plot::analysis::write_figures(a, tangle, dir)?;
    let field_tangle = a.fields_tangle(tangle)?;

    crate::io::vtk::write_vtk(
        &out("tangle_fields.vtk"),
        &field_tangle,
        &[
            ("strain", &a.fields.strain),
            ("chirality", &a.fields.chirality),
            ("curvature", &a.fields.curvature),
            ("torsion", &a.fields.torsion),
        ],
    )?;

    let mut report = report_json(a, tangle);
    if let (Value::Object(m), Value::Object(extra)) = (&mut report, matrices) {
        m.extend(extra);
    }
    write_json(&out("analysis.json"), &report)?;
    written.extend(figures);
    Ok(written)
}

/// The machine-readable report (everything but the matrices).
pub fn report_json(a: &Analysis, tangle: &Tangle) -> Value {
    let mut v = json!({
        "n_worms": tangle.n_worms(),
        "n_points": tangle.n_points(),
        "units": tangle.units(),
        "worm_radius": a.worm_radius,
        "contact_radius": a.contact_radius,
        "contact_radius_over_h": a.contact_radius / a.worm_radius,
        "total_contact_link_per_worm": a.contact.total_contact_link_per_worm,
        "mean_degree": a.contact.mean_degree,
        "contact_link_per_worm": a.contact.contact_link_per_worm,
        "degree": a.contact.degree,
        "n_contacts": a.contact.contacts.len(),
        "tangle_graph_edges": a.contact.edges.iter().map(|&(i, j, c)| json!([i, j, c])).collect::<Vec<_>>(),
        "pair_contact_links": a.contact.pair_contact_links,
        "radius_sweep": a.sweep,
        "radius_sweep_range": a.sweep_range,
        "strain_correlation": a.correlations.strain,
        "chirality_correlation": a.correlations.chirality,
        "correlation_options": a.correlation_options,
        "decorrelation_threshold": a.decorrelation_threshold,
        "field_summary": a.field_summary,
        "provenance": tangle.provenance,
        "warnings": a.warnings,
    });
    let m = v.as_object_mut().expect("object");
    if let Some(s) = &a.spacing {
        m.insert("tangle_spacing".into(), json!(s.spacing));
        m.insert("tangle_spacing_last_end".into(), json!(s.spacing_last_end));
        m.insert(
            "tangle_spacing_cut_ends_excluded".into(),
            json!(s.n_cut_ends_excluded),
        );
        m.insert(
            "tangle_spacing_over_h".into(),
            json!(s.spacing / a.worm_radius),
        );
    }
    if let Some(d) = a.strain_decorrelation_distance {
        m.insert("strain_decorrelation_distance".into(), json!(d));
        // h_eff is half the distance at which two tubes' strains decorrelate.
        m.insert("effective_radius_from_strain".into(), json!(d / 2.0));
        m.insert(
            "effective_radius_from_strain_over_h".into(),
            json!(d / 2.0 / a.worm_radius),
        );
    }
    if let Some(d) = a.chirality_decorrelation_distance {
        m.insert("chirality_decorrelation_distance".into(), json!(d));
    }
    if let Some(s) = a.fields.resample_spacing {
        m.insert("resample_spacing".into(), json!(s));
    }
    v
}

/// A short human summary for the terminal.
pub fn summary_text(a: &Analysis, tangle: &Tangle) -> String {
    let u = &tangle.units();
    let mut s = format!(
        "{} worms, {} points, h = {} {u}\ncontact radius r = {:.4} {u} ({:.2} h): T_c = {:.3}, <d> = {:.3}, {} pairs in contact, {} tangle-graph edges\n",
        tangle.n_worms(),
        tangle.n_points(),
        a.worm_radius,
        a.contact_radius,
        a.contact_radius / a.worm_radius,
        a.contact.total_contact_link_per_worm,
        a.contact.mean_degree,
        a.contact.contacts.len(),
        a.contact.edges.len(),
    );
    if let Some(sp) = &a.spacing {
        s += &format!(
            "tangle spacing l = {:.4} {u} ({:.2} h)\n",
            sp.spacing,
            sp.spacing / a.worm_radius
        );
    }
    match a.strain_decorrelation_distance {
        Some(d) => {
            s += &format!(
                "strain decorrelates (fitted rho < {}) at {:.4} {u}: h_eff ~ {:.2} h\n",
                a.decorrelation_threshold,
                d,
                d / 2.0 / a.worm_radius
            )
        }
        None => {
            s += &format!(
                "h_eff not estimated from the strain correlation: {}\n",
                a.strain_fit.not_estimated.as_deref().unwrap_or("no fit")
            )
        }
    }
    s
}

fn rows(m: &Array2<f64>) -> Vec<Vec<f64>> {
    m.rows().into_iter().map(|r| r.to_vec()).collect()
}

fn num(x: f64) -> String {
    format!("{x}")
}

fn opt(x: Option<f64>) -> String {
    x.map(num).unwrap_or_default()
}

fn write_correlation_csv(path: &Path, bins: &[CorrelationBin]) -> Result<()> {
    write_csv(
        path,
        &[
            "distance",
            "lo",
            "hi",
            "correlation",
            "pairs",
            "intra_correlation",
            "intra_pairs",
            "inter_correlation",
            "inter_pairs",
        ],
        bins.iter().map(|b| {
            vec![
                num(b.distance),
                num(b.lo),
                num(b.hi),
                opt(b.correlation),
                b.pairs.to_string(),
                opt(b.intra_correlation),
                b.intra_pairs.to_string(),
                opt(b.inter_correlation),
                b.inter_pairs.to_string(),
            ]
        }),
    )
}

fn write_edges_csv(path: &Path, edges: &[(usize, usize, f64)]) -> Result<()> {
    write_csv(
        path,
        &["i", "j", "contact_link"],
        edges
            .iter()
            .map(|&(i, j, c)| vec![i.to_string(), j.to_string(), num(c)]),
    )
}

fn write_per_worm_csv(path: &Path, a: &Analysis, tangle: &Tangle) -> Result<()> {
    let ends = |wi: usize| -> (String, String) {
        match &a.spacing {
            Some(s) => {
                let mut first = String::new();
                let mut last = String::new();
                for e in s.ends.iter().filter(|e| e.worm == wi) {
                    match e.end {
                        crate::geometry::spacing::End::First => first = num(e.distance),
                        crate::geometry::spacing::End::Last => last = num(e.distance),
                    }
                }
                (first, last)
            }
            None => (String::new(), String::new()),
        }
    };
    write_csv(
        path,
        &[
            "index",
            "id",
            "label",
            "points",
            "length",
            "contact_link",
            "degree",
            "first_end_distance",
            "last_end_distance",
            "mean_strain",
            "mean_chirality",
        ],
        tangle.worms().iter().enumerate().map(|(wi, w)| {
            let (f, l) = ends(wi);
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
            vec![
                wi.to_string(),
                w.id.to_string(),
                w.label.map(|x| x.to_string()).unwrap_or_default(),
                w.points.len().to_string(),
                num(w.length()),
                num(a.contact.contact_link_per_worm[wi]),
                a.contact.degree[wi].to_string(),
                f,
                l,
                num(mean(&a.fields.strain[wi])),
                num(mean(&a.fields.chirality[wi])),
            ]
        }),
    )
}

//! Writing an [`Analysis`]: `analysis.json` ([`AnalysisReport`]), CSV copies of every
//! matrix and curve, the fields as VTK and, with the `plot` feature, the report
//! figures (`crate::plot::analysis`).

use crate::analysis::report::{AnalysisReport, Matrix, MatrixFormat, SparsePairs};
use crate::analysis::Analysis;
use crate::error::Result;
use crate::geometry::correlation::CorrelationBin;
use crate::io::write_csv;
use crate::output::topology::{write_matrix_csv, write_pairs_csv, write_sweep_csv};
use crate::topology;
use crate::Tangle;
use ndarray::Array2;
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
    let matrices = if a.dense() {
        let lk = topology::linking_matrix(&a.table)?;
        let dist = topology::min_distance_matrix(&a.table)?;
        let clk = topology::contact_link_matrix(&a.table, r)?;
        let contact = topology::contact_matrix(&a.table, r)?;
        write_matrix_csv(&out("linking_matrix.csv"), &lk)?;
        write_matrix_csv(&out("min_distance_matrix.csv"), &dist)?;
        write_matrix_csv(&out("contact_link_matrix.csv"), &clk)?;
        write_matrix_csv(&out("contact_matrix.csv"), &contact)?;
        Matrices {
            format: MatrixFormat::Dense,
            linking: Matrix::Dense(rows(&lk)),
            min_distance: Matrix::Dense(rows(&dist)),
            contact_link: Matrix::Dense(rows(&clk)),
        }
    } else {
        let pairs = out("pairs.csv");
        write_pairs_csv(&pairs, &a.table, r)?;
        let sparse = Matrix::Sparse(SparsePairs {
            format: "sparse".into(),
            file: "pairs.csv".into(),
            columns: ["i", "j", "linking", "min_distance", "in_contact", "contact_link"]
                .map(String::from)
                .to_vec(),
            pairs: a.table.records.len(),
            note: format!("only pairs with minimum distance < 2 x {:.4} (the largest contact radius) are listed; all other pairs have no contact", a.table.max_contact_radius),
        });
        Matrices {
            format: MatrixFormat::Sparse,
            linking: sparse.clone(),
            min_distance: sparse.clone(),
            contact_link: sparse,
        }
    };

    write_sweep_csv(&out("radius_sweep.csv"), &a.sweep, Some(a.worm_radius))?;
    write_correlation_csv(&out("strain_correlation.csv"), &a.correlations.strain)?;
    write_correlation_csv(&out("chirality_correlation.csv"), &a.correlations.chirality)?;
    write_edges_csv(&out("tangle_graph_edges.csv"), &a.contact.edges)?;
    write_per_worm_csv(&out("per_worm.csv"), a, tangle)?;

    #[cfg(feature = "plot")]
    let figures = crate::plot::analysis::write_figures(a, tangle, dir)?;
    #[cfg(not(feature = "plot"))]
    let figures: Vec<PathBuf> = Vec::new();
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

    let report = AnalysisReport {
        matrix_format: Some(matrices.format),
        linking_matrix: Some(matrices.linking),
        min_distance_matrix: Some(matrices.min_distance),
        contact_link_matrix: Some(matrices.contact_link),
        ..AnalysisReport::new(a, tangle)
    };
    crate::io::report::write_report(&out("analysis.json"), &report)?;
    written.extend(figures);
    Ok(written)
}

struct Matrices {
    format: MatrixFormat,
    linking: Matrix,
    min_distance: Matrix,
    contact_link: Matrix,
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

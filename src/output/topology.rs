//! CSV forms of the topology results (pair list, matrices, radius sweep), written
//! atomically; kept in the output layer so that [`crate::topology`] only computes.
//!
//! Dense matrices suit small tangles; for large ones the pair list (only the pairs in the
//! [`PairTable`], i.e. those within reach of the largest contact radius) keeps the files
//! proportional to the number of contacts. Every value written is finite: the table never
//! holds NaN (its inputs are checked) and minimum distances of stored pairs are finite.

use crate::error::{Error, Result};
use crate::io::write_csv;
use crate::topology::contact::{contact_link, SweepPoint};
use crate::topology::pairs::PairTable;
use ndarray::Array2;
use std::path::Path;

fn check_finite(path: &Path, what: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::Numerical(format!(
            "refusing to write {}: {what} is not a finite number",
            path.display()
        )))
    }
}

/// One row per stored pair: `i,j,linking,min_distance,in_contact,contact_link` at radius `r`
/// (`in_contact` is 1 when min_distance < 2r).
pub(crate) fn write_pairs_csv(path: &Path, table: &PairTable, r: f64) -> Result<()> {
    for rec in &table.records {
        check_finite(path, &format!("pair ({}, {})", rec.i, rec.j), rec.linking)?;
        check_finite(
            path,
            &format!("pair ({}, {})", rec.i, rec.j),
            rec.min_distance,
        )?;
    }
    write_csv(
        path,
        &[
            "i",
            "j",
            "linking",
            "min_distance",
            "in_contact",
            "contact_link",
        ],
        table.records.iter().map(|rec| {
            vec![
                rec.i.to_string(),
                rec.j.to_string(),
                rec.linking.to_string(),
                rec.min_distance.to_string(),
                ((rec.min_distance < 2.0 * r) as u8).to_string(),
                contact_link(rec.linking, rec.min_distance, r).to_string(),
            ]
        }),
    )
}

/// A dense matrix as CSV, one row per line, no header.
pub(crate) fn write_matrix_csv(path: &Path, m: &Array2<f64>) -> Result<()> {
    if let Some(((i, j), v)) = m.indexed_iter().find(|(_, v)| !v.is_finite()) {
        check_finite(path, &format!("entry ({i}, {j})"), *v)?;
    }
    write_csv(
        path,
        &[],
        m.rows()
            .into_iter()
            .map(|row| row.iter().map(|v| v.to_string()).collect()),
    )
}

/// The radius sweep as `contact_radius,total_contact_link_per_worm,mean_degree`; given the
/// worm radius h, a `contact_radius_over_h` column follows `contact_radius`.
pub(crate) fn write_sweep_csv(
    path: &Path,
    sweep: &[SweepPoint],
    worm_radius: Option<f64>,
) -> Result<()> {
    let mut header = vec!["contact_radius"];
    if worm_radius.is_some() {
        header.push("contact_radius_over_h");
    }
    header.extend(["total_contact_link_per_worm", "mean_degree"]);
    write_csv(
        path,
        &header,
        sweep.iter().map(|p| {
            let mut row = vec![p.contact_radius.to_string()];
            if let Some(h) = worm_radius {
                row.push((p.contact_radius / h).to_string());
            }
            row.push(p.total_contact_link_per_worm.to_string());
            row.push(p.mean_degree.to_string());
            row
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::pairs::PairRecord;

    #[test]
    fn csv_files_round_trip_and_refuse_nan() {
        let dir = std::env::temp_dir().join(format!("tanglekit-topo-out-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let table = PairTable {
            n_worms: 3,
            max_contact_radius: 0.5,
            all_pairs: false,
            records: vec![
                PairRecord {
                    i: 0,
                    j: 2,
                    linking: -0.75,
                    min_distance: 0.4,
                },
                PairRecord {
                    i: 1,
                    j: 2,
                    linking: 0.25,
                    min_distance: 0.9,
                },
            ],
        };
        let p = dir.join("pairs.csv");
        write_pairs_csv(&p, &table, 0.3).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[1], "0,2,-0.75,0.4,1,0.75");
        assert_eq!(lines[2], "1,2,0.25,0.9,0,0");

        let m = crate::topology::contact_link_matrix(&table, 0.3).unwrap();
        let q = dir.join("c.csv");
        write_matrix_csv(&q, &m).unwrap();
        assert_eq!(
            std::fs::read_to_string(&q).unwrap(),
            "0,0,0.75\n0,0,0\n0.75,0,0\n"
        );
        let mut bad = m.clone();
        bad[[1, 1]] = f64::NAN;
        let e = write_matrix_csv(&dir.join("bad.csv"), &bad).unwrap_err();
        assert!(e.to_string().contains("(1, 1)"), "{e}");
        assert!(!dir.join("bad.csv").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}

//! Worm-pair matrices of `analyze`: contact (discrete: in contact or not) and contact
//! link cLk (continuous, zero left white). Worm indices tick on integers at cell
//! centres.

use super::axis::LinAxis;
use super::projection::{color_bar, Scale};
use super::{plot_err, render_png, FONT};
use crate::error::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

const IN_CONTACT: RGBColor = RGBColor(33, 102, 172);
const NO_CONTACT: RGBColor = RGBColor(238, 238, 238);
const SELF: RGBColor = RGBColor(255, 255, 255);

/// "r = 0.375 sim (1.25 h)".
pub(crate) fn radius_text(r: f64, h: f64, units: &str) -> String {
    format!(
        "r = {} {units} ({:.2} h)",
        super::axis::tick_label(r),
        r / h
    )
}

fn matrix_chart<DB: DrawingBackend, F>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    n: usize,
    cell: F,
) -> Result<()>
where
    F: Fn(usize, usize) -> RGBColor,
{
    let nf = n as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 20))
        .margin(15)
        .x_label_area_size(48)
        .y_label_area_size(60)
        .build_cartesian_2d(
            LinAxis::integers(-0.5, nf - 0.5),
            LinAxis::integers(nf - 0.5, -0.5),
        )
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .x_labels(if n <= 25 { n + 1 } else { 12 })
        .y_labels(if n <= 25 { n + 1 } else { 12 })
        .x_desc("worm index j")
        .y_desc("worm index i")
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series((0..n).flat_map(|i| {
            let cell = &cell;
            (0..n).map(move |j| {
                let (x, y) = (j as f64, i as f64);
                Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    cell(i, j).filled(),
                )
            })
        }))
        .map_err(plot_err)?;
    Ok(())
}

/// The contact matrix: a pair is in contact when its centrelines come closer than 2r.
/// Two colours and a legend (plus white for a worm with itself), with the pair count
/// in the title.
pub fn contact_matrix(path: &Path, matrix: &[Vec<f64>], r: f64, h: f64, units: &str) -> Result<()> {
    let n = matrix.len();
    let pairs = n * n.saturating_sub(1) / 2;
    let touching = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .filter(|&(i, j)| matrix[i][j] > 0.5)
        .count();
    let title = format!(
        "Contact at {}: {touching} of {pairs} worm pairs",
        radius_text(r, h, units)
    );
    render_png(path, (1060, 860), |root| {
        let (main, side) = root.split_horizontally(860);
        matrix_chart(&main, &title, n, |i, j| {
            if i == j {
                SELF
            } else if matrix[i][j] > 0.5 {
                IN_CONTACT
            } else {
                NO_CONTACT
            }
        })?;
        let entries = [
            (IN_CONTACT, "in contact".to_string()),
            (NO_CONTACT, "not in contact".to_string()),
            (SELF, "same worm".to_string()),
        ];
        let y0 = 80;
        for (k, (c, label)) in entries.iter().enumerate() {
            let y = y0 + 36 * k as i32;
            side.draw(&Rectangle::new([(8, y), (26, y + 18)], c.filled()))
                .map_err(plot_err)?;
            side.draw(&Rectangle::new(
                [(8, y), (26, y + 18)],
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(plot_err)?;
            side.draw(&Text::new(label.clone(), (32, y + 1), (FONT, 15)))
                .map_err(plot_err)?;
        }
        side.draw(&Text::new(
            "(min distance < 2r)",
            (32, y0 + 18),
            (FONT, 12).into_font().color(&RGBColor(90, 90, 90)),
        ))
        .map_err(plot_err)?;
        Ok(())
    })
}

/// The contact link matrix cLk = |Lk| for pairs in contact, 0 otherwise: zero white,
/// positive values on a sequential scale from 0 to the largest, with a colour bar.
pub fn contact_link_matrix(
    path: &Path,
    matrix: &[Vec<f64>],
    r: f64,
    h: f64,
    units: &str,
) -> Result<()> {
    let n = matrix.len();
    let hi = matrix
        .iter()
        .flatten()
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    let scale = Scale::Sequential {
        lo: 0.0,
        hi: if hi > 0.0 { hi } else { 1.0 },
    };
    let title = format!(
        "Contact link cLk = |Lk| of pairs in contact, {}",
        radius_text(r, h, units)
    );
    render_png(path, (1000, 860), |root| {
        let (main, bar) = root.split_horizontally(860);
        matrix_chart(&main, &title, n, |i, j| {
            let v = matrix[i][j];
            if !v.is_finite() {
                RGBColor(200, 200, 200)
            } else if v == 0.0 || i == j {
                WHITE
            } else {
                scale.color(v)
            }
        })?;
        color_bar(&bar, scale, "cLk (white: 0)")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contact_matrix_uses_exactly_the_legend_colours() {
        let dir = std::env::temp_dir().join(format!("tk-mat-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = vec![
            vec![0.0, 1.0, 0.0],
            vec![1.0, 0.0, 1.0],
            vec![0.0, 1.0, 0.0],
        ];
        let p = dir.join("c.png");
        contact_matrix(&p, &m, 0.375, 0.3, "sim").unwrap();
        let img = image::open(&p).unwrap().to_rgb8();
        // The centre of cell (0, 1) and of cell (0, 2).
        let count = |c: RGBColor| img.pixels().filter(|p| p.0 == [c.0, c.1, c.2]).count();
        assert!(count(IN_CONTACT) > 4 * 10_000, "{}", count(IN_CONTACT));
        assert!(count(NO_CONTACT) > 4 * 10_000, "{}", count(NO_CONTACT));
        contact_link_matrix(&dir.join("l.png"), &m, 0.375, 0.3, "sim").unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

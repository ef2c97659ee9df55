//! The figures of `phase-diagram`: the tangling index T(gamma, R) as a heat map with
//! the T* = 2 contour and labelled overlays (Fig. 4C), and sample trajectories among
//! obstacles coloured by contact winding (Fig. S5D-F).
//!
//! Labels are placed where they overlap no other label and no marker (trying eight
//! positions around the marker, then farther out with a leader line); a legend says
//! what circles, triangles and colours are. The contour is traced on T smoothed over
//! 3 x 3 cells ([`PhaseDiagram::smoothed`]), so that cell-to-cell Monte Carlo noise does
//! not draw islands; the cells themselves show the raw estimates.

use super::axis::{LinAxis, LogAxis};
use super::{diverging, plot_err, render_png, FONT};
use crate::error::{Error, Result};
use crate::meanfield::obstacles::Obstacles;
use crate::meanfield::phase::{Overlay, PhaseDiagram, TrajectoryPanel, T_STAR};
use crate::meanfield::tangling::Trajectory;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Colour of T on the diverging map: blue below T*, white at T*, red above, saturating
/// at T* -+ 2.
pub(crate) fn t_color(t: f64) -> RGBColor {
    diverging((t - T_STAR) / 2.0)
}

const TANGLED: RGBColor = RGBColor(118, 42, 131);
const UNTANGLED: RGBColor = RGBColor(27, 120, 55);
const GAIT: RGBColor = RGBColor(255, 200, 0);
const OTHER: RGBColor = RGBColor(40, 40, 40);

fn overlay_color(o: &Overlay) -> RGBColor {
    match o.outcome.as_deref().map(|s| s.to_ascii_lowercase()) {
        Some(s) if s.starts_with("tangl") => TANGLED,
        Some(s) if s.starts_with("untangl") => UNTANGLED,
        _ if o.gait => GAIT,
        _ => OTHER,
    }
}

type Rect = (i32, i32, i32, i32);

fn overlaps(a: &Rect, b: &Rect) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

/// Top-left corners for labels of size `sizes[k]` beside markers at `at[k]` (pixels),
/// avoiding each other, every marker (`marker` pixels around each point) and the
/// outside of `bounds`; the second value says whether a leader line is needed.
pub(crate) fn place_labels(
    at: &[(i32, i32)],
    sizes: &[(i32, i32)],
    marker: i32,
    bounds: Rect,
) -> Vec<((i32, i32), bool)> {
    let markers: Vec<Rect> = at
        .iter()
        .map(|p| (p.0 - marker, p.1 - marker, p.0 + marker, p.1 + marker))
        .collect();
    let mut placed: Vec<Rect> = Vec::new();
    let mut out = Vec::new();
    for (p, &(w, h)) in at.iter().zip(sizes) {
        let g = marker + 3;
        let base: [(i32, i32); 8] = [
            (g, -h / 2),
            (-w - g, -h / 2),
            (-w / 2, -h - g),
            (-w / 2, g),
            (g, -h - g + 4),
            (g, g - 4),
            (-w - g, -h - g + 4),
            (-w - g, g - 4),
        ];
        let mut choice = None;
        'search: for scale in [1, 2, 3, 4] {
            for &(dx, dy) in &base {
                let (dx, dy) = if scale == 1 {
                    (dx, dy)
                } else {
                    // Farther out along the same direction.
                    let ex = if dx > 0 {
                        (scale - 1) * 2 * g
                    } else if dx < -w / 2 {
                        -(scale - 1) * 2 * g
                    } else {
                        0
                    };
                    let ey = if dy > 0 {
                        (scale - 1) * 2 * g
                    } else if dy < -h / 2 {
                        -(scale - 1) * 2 * g
                    } else {
                        0
                    };
                    (dx + ex, dy + ey)
                };
                let r = (p.0 + dx, p.1 + dy, p.0 + dx + w, p.1 + dy + h);
                let inside =
                    r.0 >= bounds.0 && r.1 >= bounds.1 && r.2 <= bounds.2 && r.3 <= bounds.3;
                if inside
                    && !placed.iter().any(|q| overlaps(&r, q))
                    && !markers.iter().any(|q| overlaps(&r, q))
                {
                    choice = Some(((r.0, r.1), scale > 1));
                    placed.push(r);
                    break 'search;
                }
            }
        }
        let c = choice.unwrap_or_else(|| {
            let r = (p.0 + g, p.1 - h / 2, p.0 + g + w, p.1 + h / 2);
            placed.push(r);
            ((r.0, r.1), false)
        });
        out.push(c);
    }
    out
}

/// Draw the heat map with the T* contour and overlays.
pub fn diagram(path: &Path, d: &PhaseDiagram, overlays: &[Overlay], title: &str) -> Result<()> {
    let ge = d.gamma_axis.edges();
    let re = d.loop_axis.edges();
    let (g0, g1) = (ge[0], ge[ge.len() - 1]);
    let (r0, r1) = (re[0], re[re.len() - 1]);
    let contour = d.smoothed().contour(T_STAR);
    render_png(path, (1180, 800), |root| {
        let (main, side) = root.split_horizontally(900);
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_labels(12)
                    .y_labels(12)
                    .x_desc("chirality number gamma = alpha / (2 pi lambda)")
                    .y_desc("loop number R = v / (alpha l)")
                    .label_style((FONT, 16))
                    .axis_desc_style((FONT, 18))
                    .draw()
                    .map_err(plot_err)?;
                let ng = d.gamma.len();
                chart
                    .draw_series(d.cells.iter().enumerate().map(|(k, c)| {
                        let (i, j) = (k % ng, k / ng);
                        Rectangle::new(
                            [(ge[i], re[j]), (ge[i + 1], re[j + 1])],
                            t_color(c.mean).filled(),
                        )
                    }))
                    .map_err(plot_err)?;
                chart
                    .draw_series(
                        contour
                            .iter()
                            .map(|s| PathElement::new(vec![s[0], s[1]], BLACK.stroke_width(3))),
                    )
                    .map_err(plot_err)?;
                for o in overlays.iter().filter(|o| o.small) {
                    let p = (o.gamma, o.loop_number);
                    chart
                        .draw_series([TriangleMarker::new(p, 4, BLACK.mix(0.6).filled())])
                        .map_err(plot_err)?;
                }
                let big: Vec<&Overlay> = overlays.iter().filter(|o| !o.small).collect();
                for o in &big {
                    let c = overlay_color(o);
                    let p = (o.gamma, o.loop_number);
                    if o.gait {
                        chart
                            .draw_series([
                                TriangleMarker::new(p, 9, c.filled()),
                                TriangleMarker::new(p, 9, BLACK.stroke_width(1)),
                            ])
                            .map_err(plot_err)?;
                    } else {
                        chart
                            .draw_series([
                                Circle::new(p, 7, c.filled()),
                                Circle::new(p, 7, BLACK.stroke_width(1)),
                            ])
                            .map_err(plot_err)?;
                    }
                }
                // Labels last, where they hide no marker and no other label.
                let font = (FONT, 14).into_font();
                let at: Vec<(i32, i32)> = big
                    .iter()
                    .map(|o| chart.backend_coord(&(o.gamma, o.loop_number)))
                    .collect();
                let sizes: Vec<(i32, i32)> = big
                    .iter()
                    .map(|o| {
                        let (w, h) = main
                            .estimate_text_size(&o.label, &TextStyle::from(font.clone()))
                            .unwrap_or((8 * o.label.len() as u32, 14));
                        (w as i32 + 6, h as i32 + 4)
                    })
                    .collect();
                let (xr, yr) = chart.plotting_area().get_pixel_range();
                let spots = place_labels(&at, &sizes, 10, (xr.start, yr.start, xr.end, yr.end));
                for ((o, &(w, h)), (&p, &(tl, leader))) in
                    big.iter().zip(&sizes).zip(at.iter().zip(&spots))
                {
                    if leader {
                        let c = (tl.0 + w / 2, tl.1 + h / 2);
                        main.draw(&PathElement::new(
                            vec![p, c],
                            BLACK.mix(0.7).stroke_width(1),
                        ))
                        .map_err(plot_err)?;
                    }
                    main.draw(&Rectangle::new(
                        [tl, (tl.0 + w, tl.1 + h)],
                        WHITE.mix(0.85).filled(),
                    ))
                    .map_err(plot_err)?;
                    main.draw(&Text::new(
                        o.label.clone(),
                        (tl.0 + 3, tl.1 + 2),
                        font.clone().color(&BLACK),
                    ))
                    .map_err(plot_err)?;
                }
                Ok::<(), Error>(())
            }};
        }
        let mut b = ChartBuilder::on(&main);
        b.caption(title, (FONT, 20))
            .margin(15)
            .x_label_area_size(55)
            .y_label_area_size(70);
        match (d.gamma_axis.log, d.loop_axis.log) {
            (true, true) => body!(b
                .build_cartesian_2d(LogAxis { lo: g0, hi: g1 }, LogAxis { lo: r0, hi: r1 })
                .map_err(plot_err)?),
            (true, false) => body!(b
                .build_cartesian_2d(LogAxis { lo: g0, hi: g1 }, LinAxis::new(r0, r1))
                .map_err(plot_err)?),
            (false, true) => body!(b
                .build_cartesian_2d(LinAxis::new(g0, g1), LogAxis { lo: r0, hi: r1 })
                .map_err(plot_err)?),
            (false, false) => body!(b
                .build_cartesian_2d(LinAxis::new(g0, g1), LinAxis::new(r0, r1))
                .map_err(plot_err)?),
        }?;
        let (bar, legend) = side.split_vertically(420);
        color_bar_t(&bar)?;
        draw_legend(&legend, overlays)
    })
}

/// Colour bar for T in [0, 4] with T* marked.
fn color_bar_t<DB: DrawingBackend>(bar: &DrawingArea<DB, Shift>) -> Result<()> {
    let mut cb = ChartBuilder::on(bar)
        .margin_top(60)
        .margin_bottom(10)
        .margin_right(180)
        .margin_left(10)
        // Room for the labels plus a visible tick: with 40 px and plotters' 3 px ticks
        // the labels sat against the bar and read as "1." "2." "3.".
        .y_label_area_size(50)
        .caption("T", (FONT, 20))
        .build_cartesian_2d(0.0..1.0, LinAxis::new(0.0, 4.0))
        .map_err(plot_err)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .set_all_tick_mark_size(8)
        .label_style((FONT, 16))
        .draw()
        .map_err(plot_err)?;
    cb.draw_series((0..200).map(|k| {
        let t0 = 4.0 * k as f64 / 200.0;
        let t1 = 4.0 * (k + 1) as f64 / 200.0;
        Rectangle::new([(0.0, t0), (1.0, t1)], t_color(0.5 * (t0 + t1)).filled())
    }))
    .map_err(plot_err)?;
    cb.draw_series([PathElement::new(
        vec![(0.0, T_STAR), (1.0, T_STAR)],
        BLACK.stroke_width(3),
    )])
    .map_err(plot_err)?;
    Ok(())
}

/// What the marks mean, for the kinds present.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    overlays: &[Overlay],
) -> Result<()> {
    let font = (FONT, 14).into_font();
    let mut y = 10;
    let line = |area: &DrawingArea<DB, Shift>, y: i32, text: &str| -> Result<()> {
        area.draw(&Text::new(text.to_string(), (40, y - 7), font.clone()))
            .map_err(plot_err)
    };
    area.draw(&PathElement::new(
        vec![(8, y), (30, y)],
        BLACK.stroke_width(3),
    ))
    .map_err(plot_err)?;
    line(area, y, "T* = 2 (T smoothed")?;
    area.draw(&Text::new("over 3 x 3 cells)", (40, y + 9), font.clone()))
        .map_err(plot_err)?;
    y += 40;
    let any = |f: &dyn Fn(&Overlay) -> bool| overlays.iter().any(f);
    let is_point = |c: RGBColor| move |o: &Overlay| !o.gait && overlay_color(o) == c;
    let point_kinds = [
        (TANGLED, "point: tangled"),
        (UNTANGLED, "point: untangled"),
        (OTHER, "point (--points)"),
    ];
    for (c, text) in point_kinds {
        if any(&is_point(c)) {
            area.draw(&Circle::new((19, y), 7, c.filled()))
                .map_err(plot_err)?;
            area.draw(&Circle::new((19, y), 7, BLACK.stroke_width(1)))
                .map_err(plot_err)?;
            line(area, y, text)?;
            y += 26;
        }
    }
    if any(&|o: &Overlay| o.gait && !o.small) {
        area.draw(&TriangleMarker::new((19, y), 9, GAIT.filled()))
            .map_err(plot_err)?;
        area.draw(&TriangleMarker::new((19, y), 9, BLACK.stroke_width(1)))
            .map_err(plot_err)?;
        line(area, y, "fitted gait (--gaits)")?;
        y += 26;
    }
    if any(&|o: &Overlay| o.small) {
        area.draw(&TriangleMarker::new((19, y), 4, BLACK.mix(0.6).filled()))
            .map_err(plot_err)?;
        line(area, y, "one fitted track")?;
    }
    Ok(())
}

/// Draw one sample trajectory a panel among the obstacles in view (disks of the
/// contact radius coloured by cW_p, grey for 0, ringed when cW_p > 1, a dot at the
/// start), all panels on one scale. `omitted` overlay points had no panel.
pub fn trajectories(
    path: &Path,
    panels: &[TrajectoryPanel],
    trajs: &[Trajectory],
    obstacles: &Obstacles,
    omitted: usize,
) -> Result<()> {
    if panels.is_empty() {
        return Err(Error::Invalid("no trajectory panels to draw".into()));
    }
    let cols = panels.len().min(3);
    let rows = panels.len().div_ceil(cols);
    let (pw, ph) = (440u32, 480u32);
    const CW_MAX: f64 = 3.0;
    let cw_color = |cw: f64| {
        if cw == 0.0 {
            RGBColor(215, 215, 215)
        } else {
            super::sequential(cw / CW_MAX)
        }
    };
    // One scale for every panel: the widest path decides.
    let half = trajs
        .iter()
        .map(|t| {
            let b = crate::meanfield::winding::bounds(&t.path);
            0.5 * (b[1] - b[0]).max(b[3] - b[2]) + 1.0
        })
        .fold(1.0, f64::max);
    let head = 34u32;
    render_png(
        path,
        (pw * cols as u32, ph * rows as u32 + 70 + head),
        |root| {
            let (top, rest) = root.split_vertically(head);
            let mut note = "Sample trajectories, all panels on one scale; lengths in units of the obstacle spacing l".to_string();
            if omitted > 0 {
                note += &format!(
                    "; the first {} of {} overlay points shown",
                    panels.len(),
                    panels.len() + omitted
                );
            }
            top.draw(&Text::new(note, (12, 8), (FONT, 15)))
                .map_err(plot_err)?;
            let (grid, legend) = rest.split_vertically(ph * rows as u32);
            let areas = grid.split_evenly((rows, cols));
            for ((area, panel), t) in areas.iter().zip(panels).zip(trajs) {
                let caption = format!(
                    "{}: gamma {:.2}, R {:.2}: {} with cW > 1",
                    panel.label, panel.settings.gamma, panel.settings.loop_number, t.score
                );
                let area = area.titled(&caption, (FONT, 15)).map_err(plot_err)?;
                let (aw, ah) = area.dim_in_pixel();
                let (w, h) = (
                    (aw as f64 - 16.0 - 45.0).max(10.0),
                    (ah as f64 - 16.0 - 40.0).max(10.0),
                );
                let b = crate::meanfield::winding::bounds(&t.path);
                let (hx, hy) = if w > h {
                    (half * w / h, half)
                } else {
                    (half, half * h / w)
                };
                let (cx, cy) = (0.5 * (b[0] + b[1]), 0.5 * (b[2] + b[3]));
                let view = [cx - hx, cx + hx, cy - hy, cy + hy];
                let mut chart = ChartBuilder::on(&area)
                    .margin(8)
                    .x_label_area_size(40)
                    .y_label_area_size(45)
                    .build_cartesian_2d(
                        LinAxis::new(view[0], view[1]),
                        LinAxis::new(view[2], view[3]),
                    )
                    .map_err(plot_err)?;
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_desc("x / l")
                    .y_desc("y / l")
                    .label_style((FONT, 11))
                    .axis_desc_style((FONT, 13))
                    .draw()
                    .map_err(plot_err)?;
                let per_unit = w / (view[1] - view[0]);
                let radius = ((panel.settings.contact * per_unit).round() as i32).max(2);
                let mut disks = Vec::new();
                obstacles.for_each_in_box(view, |_, p| {
                    let cw = t
                        .contacts
                        .iter()
                        .find(|c| c.position == p)
                        .map(|c| c.winding.abs())
                        .unwrap_or(0.0);
                    disks.push((p, cw));
                });
                chart
                    .draw_series(
                        disks.iter().map(|&(p, cw)| {
                            Circle::new((p[0], p[1]), radius, cw_color(cw).filled())
                        }),
                    )
                    .map_err(plot_err)?;
                chart
                    .draw_series(
                        disks.iter().filter(|d| d.1 > 1.0).map(|&(p, _)| {
                            Circle::new((p[0], p[1]), radius, BLACK.stroke_width(2))
                        }),
                    )
                    .map_err(plot_err)?;
                chart
                    .draw_series([super::ThickPath::new(
                        t.path.iter().map(|q| (q[0], q[1])).collect::<Vec<_>>(),
                        2.0,
                        RGBColor(200, 30, 30),
                    )])
                    .map_err(plot_err)?;
                let s = t.path[0];
                chart
                    .draw_series([Circle::new((s[0], s[1]), 5, BLACK.filled())])
                    .map_err(plot_err)?;
            }
            // Legend: colour of the contact winding cW_p.
            let (lw, _) = legend.dim_in_pixel();
            let mut cb = ChartBuilder::on(&legend)
                .margin_left(lw as i32 / 4)
                .margin_right(lw as i32 / 4)
                .margin_bottom(5)
                .x_label_area_size(36)
                .build_cartesian_2d(LinAxis::new(0.0, CW_MAX), 0.0..1.0)
                .map_err(plot_err)?;
            cb.configure_mesh()
                .disable_mesh()
                .disable_y_axis()
                .x_labels(7)
                .x_desc("contact winding cW_p (grey: no contact; ringed: cW_p > 1; dot: start)")
                .label_style((FONT, 12))
                .axis_desc_style((FONT, 13))
                .draw()
                .map_err(plot_err)?;
            cb.draw_series((0..150).map(|k| {
                let a = CW_MAX * k as f64 / 150.0;
                let b = CW_MAX * (k + 1) as f64 / 150.0;
                Rectangle::new([(a, 0.0), (b, 1.0)], cw_color(0.5 * (a + b)).filled())
            }))
            .map_err(plot_err)?;
            Ok(())
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_avoid_each_other_and_the_markers() {
        // Three markers close together, as the purple/green triangle and diamond gaits
        // sit on the diagram.
        let at = [(300, 300), (312, 304), (300, 318), (600, 100)];
        let sizes = [(110, 18), (120, 18), (100, 18), (80, 18)];
        let spots = place_labels(&at, &sizes, 10, (0, 0, 900, 700));
        let rects: Vec<Rect> = spots
            .iter()
            .zip(&sizes)
            .map(|(((x, y), _), (w, h))| (*x, *y, x + w, y + h))
            .collect();
        for (i, a) in rects.iter().enumerate() {
            for (j, b) in rects.iter().enumerate() {
                assert!(
                    i == j || !overlaps(a, b),
                    "labels {i} and {j} overlap: {a:?} {b:?}"
                );
            }
            for p in &at {
                let m = (p.0 - 10, p.1 - 10, p.0 + 10, p.1 + 10);
                assert!(!overlaps(a, &m), "label {i} covers the marker at {p:?}");
            }
            assert!(a.0 >= 0 && a.1 >= 0 && a.2 <= 900 && a.3 <= 700);
        }
    }
}

//! The ensemble figures: T_c(t) of every member, one colour per condition, and the
//! members on the mean-field phase diagram coloured by what their simulation did.

use super::axis::LinAxis;
use super::{
    distinct_color, legend_line, padded_range, plot_err, render_png, ThickPath, FONT, SIZE,
};
use crate::ensemble::{EnsembleReport, TANGLED_TC};
use crate::error::Result;
use crate::meanfield::phase::{Overlay, PhaseDiagram};
use plotters::prelude::*;
use std::path::Path;

/// T_c(t) of all members of `rep`, coloured by their varied values other than the
/// seed (replicates share a colour, one legend entry per condition), with the
/// tangling threshold T_c = 2 dashed. Drawn smoothed, as Fig. 3F and 4E
/// ([`crate::ensemble::merge::smooth_contact_link`]), over the raw T_c(t) in a
/// lighter shade of the same colour.
pub(crate) fn contact_link_by_group(path: &Path, rep: &EnsembleReport) -> Result<()> {
    let mut groups: Vec<String> = Vec::new();
    for m in &rep.members {
        let g = m.group_label();
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    let pts = rep
        .members
        .iter()
        .flat_map(|m| m.contact_link.iter())
        .map(|r| (r.time, r.total_contact_link_per_worm));
    let (x0, x1) = padded_range(pts.clone().map(|p| p.0));
    let (y0, y1) = padded_range(pts.map(|p| p.1).chain([0.0, TANGLED_TC + 0.2]));
    let title = format!(
        "{} members, {} tangled (final T_c > {TANGLED_TC})",
        rep.n_members, rep.n_tangled
    );
    render_png(path, SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(&title, (FONT, 24))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(LinAxis::new(x0, x1), LinAxis::new(y0, y1))
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("time t (simulation time units)")
            .y_desc("total contact link per worm T_c")
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(plot_err)?;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, TANGLED_TC), (x1, TANGLED_TC)],
                8,
                6,
                BLACK.stroke_width(1),
            ))
            .map_err(plot_err)?;
        for (g, name) in groups.iter().enumerate() {
            let c = distinct_color(g, groups.len());
            let mut first = true;
            for m in rep.members.iter().filter(|m| &m.group_label() == name) {
                let raw: Vec<(f64, f64)> = m
                    .contact_link
                    .iter()
                    .map(|r| (r.time, r.total_contact_link_per_worm))
                    .collect();
                chart
                    .draw_series([ThickPath::new(raw, 1.0, c.mix(0.35))])
                    .map_err(plot_err)?;
                let line: Vec<(f64, f64)> = m
                    .contact_link
                    .iter()
                    .zip(&m.contact_link_smoothed)
                    .map(|(r, &t)| (r.time, t))
                    .collect();
                let s = chart
                    .draw_series([ThickPath::new(line, 2.0, c)])
                    .map_err(plot_err)?;
                if first {
                    s.label(name.clone())
                        .legend(move |(x, y)| legend_line((x, y), c));
                    first = false;
                }
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(plot_err)?;
        Ok(())
    })
}

/// The members of `rep` with a measured (gamma, R) on the mean-field diagram `d`,
/// drawn with phase-diagram's rendering (heat map of T, the T* = 2 contour), each a
/// circle labelled by its index and coloured by its simulated outcome: tangled (final
/// T_c > 2) or untangled. The paper's test of the diagram (Fig. 4C, D; SI Fig. S7A),
/// with as many simulations as the plan has. The title counts the members that could
/// not be placed (no fitted gait or no frame in the spacing window) and those outside
/// the diagram's ranges.
pub(crate) fn members_on_phase_diagram(
    path: &Path,
    d: &PhaseDiagram,
    rep: &EnsembleReport,
) -> Result<()> {
    let ge = d.gamma_axis.edges();
    let re = d.loop_axis.edges();
    let inside =
        |g: f64, r: f64| g >= ge[0] && g <= ge[ge.len() - 1] && r >= re[0] && r <= re[re.len() - 1];
    let placed: Vec<(&crate::ensemble::MemberResult, (f64, f64))> = rep
        .members
        .iter()
        .filter_map(|m| Some((m, m.phase_point()?)))
        .collect();
    let overlays: Vec<Overlay> = placed
        .iter()
        .filter(|(_, (g, r))| inside(*g, *r))
        .map(|(m, (gamma, loop_number))| Overlay {
            label: format!("{}", m.index),
            gamma: *gamma,
            loop_number: *loop_number,
            outcome: Some(if m.tangled { "tangled" } else { "untangled" }.into()),
            gait: false,
            small: false,
        })
        .collect();
    let mut title = format!(
        "{} of {} members at their measured (gamma, R)",
        overlays.len(),
        rep.members.len()
    );
    let unplaced = rep.members.len() - placed.len();
    if unplaced > 0 {
        title.push_str(&format!("; {unplaced} without gait fit or spacing"));
    }
    let outside = placed.len() - overlays.len();
    if outside > 0 {
        title.push_str(&format!("; {outside} off the diagram"));
    }
    super::phase::diagram(path, d, &overlays, &title)
}

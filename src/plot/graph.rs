//! The tangle graph (Fig. 2D): one node per worm, an edge per pair with contact link
//! cLk >= 1/2, edge width by cLk class.
//!
//! Layout: the worms sit on a circle, grouped by connected component (largest first,
//! isolated worms last), each group in the order of the direction of its worms'
//! centroids (top view) from the group's centre, so that spatial neighbours tend to
//! be circle neighbours. A straight edge between two points of a circle meets the
//! circle nowhere else, so no edge crosses a node it does not join: the closest an
//! edge comes to another node is the sagitta R (1 - cos(2 pi / slots)) of the chord
//! skipping one slot, and node radii are chosen below it ([`CircleLayout`]). Nodes are
//! coloured by component, with a legend of components and of edge widths.

use super::{distinct_color, plot_err, render_png, thick_polyline, FONT};
use crate::error::Result;
use plotters::prelude::*;
use std::path::Path;

/// Edge width classes: (lowest cLk of the class, width in pixels).
pub(crate) const EDGE_CLASSES: [(f64, f64); 4] = [(0.5, 1.0), (1.0, 2.5), (1.5, 4.5), (2.5, 7.0)];

/// Pixel width of an edge of contact link `c`.
pub(crate) fn edge_width(c: f64) -> f64 {
    EDGE_CLASSES
        .iter()
        .rev()
        .find(|(lo, _)| c >= *lo)
        .map(|e| e.1)
        .unwrap_or(EDGE_CLASSES[0].1)
}

const ISOLATED: RGBColor = RGBColor(190, 190, 190);

/// Node positions on a circle (pixels, centre `centre`, radius `radius`) and the node
/// radius that keeps every edge off every node it does not join.
#[derive(Debug, Clone, PartialEq)]
pub struct CircleLayout {
    pub positions: Vec<(f64, f64)>,
    pub node_radius: f64,
    /// Slot of each worm around the circle (gaps between groups included).
    pub slot: Vec<usize>,
    pub slots: usize,
}

impl CircleLayout {
    /// Lay out `n` worms with tangle-graph component `component[i]` and top-view
    /// centroid `centroids[i]` (see the module docs).
    pub(crate) fn new(
        component: &[usize],
        centroids: &[(f64, f64)],
        edges: &[(usize, usize, f64)],
        centre: (f64, f64),
        radius: f64,
    ) -> CircleLayout {
        let n = component.len();
        let n_comp = component.iter().copied().max().map_or(0, |m| m + 1);
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_comp];
        for (i, &c) in component.iter().enumerate() {
            members[c].push(i);
        }
        // Largest groups first, isolated worms together at the end; ties by the lowest
        // worm index (component labels follow it).
        let mut groups: Vec<Vec<usize>> = members.into_iter().filter(|m| !m.is_empty()).collect();
        groups.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
        let (multi, single): (Vec<_>, Vec<_>) = groups.into_iter().partition(|g| g.len() > 1);
        let mut order: Vec<Vec<usize>> = Vec::new();
        for mut g in multi {
            let (cx, cy) = g.iter().fold((0.0, 0.0), |a, &i| {
                (a.0 + centroids[i].0, a.1 + centroids[i].1)
            });
            let (cx, cy) = (cx / g.len() as f64, cy / g.len() as f64);
            let angle = |i: usize| (centroids[i].1 - cy).atan2(centroids[i].0 - cx);
            g.sort_by(|&a, &b| angle(b).total_cmp(&angle(a)).then(a.cmp(&b)));
            order.push(g);
        }
        let isolated: Vec<usize> = single.into_iter().flatten().collect();
        if !isolated.is_empty() {
            order.push(isolated);
        }
        let gaps = if order.len() > 1 { order.len() } else { 0 };
        let slots = (n + gaps).max(1);
        let mut slot = vec![0usize; n];
        let mut k = 0;
        for g in &order {
            for &i in g {
                slot[i] = k;
                k += 1;
            }
            if gaps > 0 {
                k += 1;
            }
        }
        let step = std::f64::consts::TAU / slots as f64;
        // Clockwise from the top.
        let positions = slot
            .iter()
            .map(|&s| {
                let t = std::f64::consts::FRAC_PI_2 - s as f64 * step;
                (centre.0 + radius * t.cos(), centre.1 - radius * t.sin())
            })
            .collect();
        let sagitta = if slots >= 3 {
            radius * (1.0 - step.cos())
        } else {
            radius
        };
        let widest = edges.iter().map(|e| edge_width(e.2)).fold(0.0, f64::max);
        // Below the sagitta by half the widest edge and a pixel; at least 2 px, so
        // that beyond about 40 worms (or with very wide edges) only the geometric
        // guarantee (an edge meets the circle at its two ends only) remains.
        let node_radius = (sagitta - widest / 2.0 - 1.0).clamp(2.0, 11.0);
        CircleLayout {
            positions,
            node_radius,
            slot,
            slots,
        }
    }

    /// Smallest distance, in pixels, from a node to an edge (segment) it does not
    /// join, minus the node radius and half the edge's width: positive when every
    /// edge stays clear of every other node.
    pub fn clearance(&self, edges: &[(usize, usize, f64)]) -> f64 {
        let mut worst = f64::INFINITY;
        for &(i, j, c) in edges {
            let (a, b) = (self.positions[i], self.positions[j]);
            for (k, &p) in self.positions.iter().enumerate() {
                if k == i || k == j {
                    continue;
                }
                let d = point_segment_distance(p, a, b);
                worst = worst.min(d - self.node_radius - edge_width(c) / 2.0);
            }
        }
        worst
    }
}

fn point_segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p.0 - a.0 - t * dx).powi(2) + (p.1 - a.1 - t * dy).powi(2)).sqrt()
}

/// Everything the tangle-graph figure needs.
pub(crate) struct GraphData<'a> {
    /// Node labels (worm ids).
    pub labels: Vec<String>,
    /// Top-view centroid of each worm.
    pub centroids: Vec<(f64, f64)>,
    /// Edges `(i, j, cLk)` with cLk >= 1/2.
    pub edges: &'a [(usize, usize, f64)],
    /// Tangle-graph component of each worm.
    pub component: &'a [usize],
    pub title: String,
}

/// Draw the tangle graph (module docs).
pub(crate) fn tangle_graph(path: &Path, g: &GraphData<'_>) -> Result<()> {
    let n = g.labels.len();
    let size = (1150u32, 860u32);
    let centre = (430.0, 470.0);
    let radius = 330.0;
    let layout = CircleLayout::new(g.component, &g.centroids, g.edges, centre, radius);
    // Component colours: groups of two or more worms, largest first.
    let mut comp_sizes: Vec<(usize, usize)> = Vec::new();
    for &c in g.component {
        match comp_sizes.iter_mut().find(|e| e.0 == c) {
            Some(e) => e.1 += 1,
            None => comp_sizes.push((c, 1)),
        }
    }
    comp_sizes.retain(|e| e.1 > 1);
    comp_sizes.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let n_multi = comp_sizes.len();
    let color_of = |c: usize| -> RGBColor {
        match comp_sizes.iter().position(|e| e.0 == c) {
            Some(k) => distinct_color(k, n_multi),
            None => ISOLATED,
        }
    };
    let labelled = n <= 60;
    let isolated = g
        .component
        .iter()
        .filter(|&&c| !comp_sizes.iter().any(|e| e.0 == c))
        .count();
    render_png(path, size, |root| {
        root.draw(&Text::new(g.title.clone(), (20, 12), (FONT, 21)))
            .map_err(plot_err)?;
        let note = "worms on a circle, grouped by connected component, each group ordered by the direction of its worms from the group's centre (top view)";
        root.draw(&Text::new(
            note,
            (20, 42),
            (FONT, 13).into_font().color(&RGBColor(80, 80, 80)),
        ))
        .map_err(plot_err)?;
        // Edges, thinnest first.
        let mut edges: Vec<&(usize, usize, f64)> = g.edges.iter().collect();
        edges.sort_by(|a, b| a.2.total_cmp(&b.2));
        let pix = |i: usize| {
            let p = layout.positions[i];
            (p.0.round() as i32, p.1.round() as i32)
        };
        root.draw(&EdgeSet {
            lines: edges
                .iter()
                .map(|&&(i, j, c)| (pix(i), pix(j), edge_width(c)))
                .collect(),
        })
        .map_err(plot_err)?;
        let r = layout.node_radius.round() as i32;
        for i in 0..n {
            let c = color_of(g.component[i]);
            root.draw(&Circle::new(pix(i), r, c.filled()))
                .map_err(plot_err)?;
            root.draw(&Circle::new(pix(i), r, BLACK.mix(0.7).stroke_width(1)))
                .map_err(plot_err)?;
        }
        if labelled {
            let step = std::f64::consts::TAU / layout.slots as f64;
            for i in 0..n {
                let t = std::f64::consts::FRAC_PI_2 - layout.slot[i] as f64 * step;
                let rr = radius + layout.node_radius + 14.0;
                let (x, y) = (centre.0 + rr * t.cos(), centre.1 - rr * t.sin());
                let font = (FONT, 14).into_font();
                let (tw, th) = root
                    .estimate_text_size(&g.labels[i], &TextStyle::from(font.clone()))
                    .map_err(plot_err)?;
                // Anchor on the side away from the circle.
                let ax = x - (tw as f64) * (0.5 - 0.5 * t.cos());
                let ay = y - th as f64 / 2.0;
                root.draw(&Text::new(
                    g.labels[i].clone(),
                    (ax.round() as i32, ay.round() as i32),
                    font,
                ))
                .map_err(plot_err)?;
            }
        }
        // Legends: edge widths, then components.
        let lx = 880;
        let mut y = 110;
        root.draw(&Text::new("edge width: contact link", (lx, y), (FONT, 15)))
            .map_err(plot_err)?;
        y += 26;
        for (k, (lo, w)) in EDGE_CLASSES.iter().enumerate() {
            let label = match EDGE_CLASSES.get(k + 1) {
                Some((hi, _)) => format!("{lo} <= cLk < {hi}"),
                None => format!("cLk >= {lo}"),
            };
            root.draw(&EdgeSet {
                lines: vec![((lx, y + 8), (lx + 40, y + 8), *w)],
            })
            .map_err(plot_err)?;
            root.draw(&Text::new(label, (lx + 50, y), (FONT, 14)))
                .map_err(plot_err)?;
            y += 24;
        }
        y += 16;
        root.draw(&Text::new("node colour: component", (lx, y), (FONT, 15)))
            .map_err(plot_err)?;
        y += 26;
        let shown = comp_sizes.len().min(10);
        for (k, &(_, size)) in comp_sizes.iter().take(shown).enumerate() {
            root.draw(&Circle::new(
                (lx + 8, y + 8),
                7,
                distinct_color(k, n_multi).filled(),
            ))
            .map_err(plot_err)?;
            root.draw(&Text::new(
                format!("{size} worms"),
                (lx + 24, y),
                (FONT, 14),
            ))
            .map_err(plot_err)?;
            y += 22;
        }
        if comp_sizes.len() > shown {
            root.draw(&Text::new(
                format!("... {} more components", comp_sizes.len() - shown),
                (lx, y),
                (FONT, 14),
            ))
            .map_err(plot_err)?;
            y += 22;
        }
        if isolated > 0 {
            root.draw(&Circle::new((lx + 8, y + 8), 7, ISOLATED.filled()))
                .map_err(plot_err)?;
            root.draw(&Text::new(
                format!("{isolated} without an edge"),
                (lx + 24, y),
                (FONT, 14),
            ))
            .map_err(plot_err)?;
            y += 22;
        }
        if !labelled {
            root.draw(&Text::new(
                format!("{n} worms: labels omitted"),
                (lx, y + 10),
                (FONT, 13),
            ))
            .map_err(plot_err)?;
        }
        Ok(())
    })
}

/// An edge from one pixel to another, with its width.
type EdgeLine = ((i32, i32), (i32, i32), f64);

/// Straight edges in pixels, translucent so that overlaps read as density.
struct EdgeSet {
    lines: Vec<EdgeLine>,
}

impl<'a> plotters::element::PointCollection<'a, (i32, i32)> for &'a EdgeSet {
    type Point = (i32, i32);
    type IntoIter = std::iter::Once<(i32, i32)>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::once((0, 0))
    }
}

impl<DB: DrawingBackend> plotters::element::Drawable<DB> for EdgeSet {
    fn draw<I: Iterator<Item = (i32, i32)>>(
        &self,
        mut pos: I,
        backend: &mut DB,
        _: (u32, u32),
    ) -> std::result::Result<(), plotters_backend::DrawingErrorKind<DB::ErrorType>> {
        let o = pos.next().unwrap_or((0, 0));
        for &(a, b, w) in &self.lines {
            let a = (a.0 + o.0, a.1 + o.1);
            let b = (b.0 + o.0, b.1 + o.1);
            thick_polyline(backend, &[a, b], w, RGBColor(40, 40, 40).mix(0.55))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_edge_passes_over_a_node_it_does_not_join() {
        // Every pair of a group linked: 21 worms in one component (the authors' tangled
        // cluster has 54 edges among 21 worms), 30 worms in two, 8 isolated worms.
        for (n, groups, clk) in [(21usize, 1usize, 3.0), (30, 2, 0.7), (8, 8, 1.0)] {
            let component: Vec<usize> = (0..n).map(|i| i % groups).collect();
            let centroids: Vec<(f64, f64)> = (0..n)
                .map(|i| ((i as f64 * 1.7).sin() * 5.0, (i as f64 * 0.9).cos() * 3.0))
                .collect();
            let edges: Vec<(usize, usize, f64)> = (0..n)
                .flat_map(|i| (i + 1..n).map(move |j| (i, j, clk)))
                .filter(|&(i, j, _)| component[i] == component[j])
                .collect();
            let l = CircleLayout::new(&component, &centroids, &edges, (430.0, 470.0), 330.0);
            let c = l.clearance(&edges);
            assert!(c > 0.0, "{n} worms: an edge comes within {c} px of a node");
            assert!(l.node_radius >= 3.0, "{}", l.node_radius);
            // Groups occupy contiguous slots.
            for g in 0..groups {
                let mut s: Vec<usize> = (0..n)
                    .filter(|&i| component[i] == g)
                    .map(|i| l.slot[i])
                    .collect();
                s.sort_unstable();
                assert!(s.windows(2).all(|w| w[1] == w[0] + 1), "{s:?}");
            }
        }
        assert_eq!(edge_width(0.5), 1.0);
        assert_eq!(edge_width(1.2), 2.5);
        assert_eq!(edge_width(9.0), 7.0);
    }
}

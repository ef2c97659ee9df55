//! The figures of `simulate`: start and end snapshots on one range with the floor,
//! the container wall and the heads, T_c over time, and the frames of `run.gif`.

use super::projection::{draw_panels, Bounds, Layout, Scene, View};
use super::{line_chart_with, plot_err, Marks, FONT};
use crate::error::Result;
use crate::tangle::Tangle;
use plotters::prelude::*;
use std::path::Path;

/// One state of a run as drawn.
pub struct Frame<'a> {
    pub tangle: &'a Tangle,
    /// Head vertex of each worm.
    pub heads: &'a [usize],
    pub title: String,
}

/// The scene's furniture: the floor plane z = 0 (when on) and the container radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Container {
    pub floor: bool,
    pub wall_radius: Option<f64>,
    /// Worm radius h (tube width and margins).
    pub h: f64,
}

/// A wall farther than this many times the worms' reach from the axis is not drawn
/// (a note says where it is): the 21-worm cluster sits in a disk of radius 135
/// while spanning about 24.
const WALL_IN_VIEW: f64 = 2.5;

/// The range shared by every frame in `frames`, and whether the wall is inside it.
pub(crate) fn common_bounds(frames: &[&Tangle], c: &Container) -> (Bounds, bool) {
    let mut b: Option<Bounds> = None;
    for t in frames {
        if let Some(fb) = Bounds::of_tangle(t) {
            b = Some(match b {
                Some(x) => x.union(&fb),
                None => fb,
            });
        }
    }
    let mut b = b
        .unwrap_or(Bounds {
            lo: [-1.0; 3],
            hi: [1.0; 3],
        })
        .padded(2.0 * c.h);
    let wall_shown = match c.wall_radius {
        Some(r) if r <= WALL_IN_VIEW * b.reach_xy() => {
            b = b.with_wall(r * 1.03);
            true
        }
        _ => false,
    };
    if c.floor {
        // A strip of floor below z = 0 shows where it is.
        b = b.with_floor(0.0);
        b.lo[2] = -(1.5 * c.h).max(0.05 * b.hi[2]);
    }
    (b, wall_shown)
}

fn scene<'a>(f: &Frame<'a>, bounds: Bounds, c: &Container, wall_shown: bool) -> Scene<'a> {
    let mut s = Scene::new(f.tangle);
    s.bounds = bounds;
    s.tube_radius = Some(c.h);
    s.floor = c.floor.then_some(0.0);
    s.wall = if wall_shown { c.wall_radius } else { None };
    s.heads = Some(f.heads);
    s
}

fn notes(c: &Container, wall_shown: bool, n: usize) -> Vec<String> {
    let mut v = vec![format!(
        "{n} worms, one colour each, drawn as tubes of radius h = {}; black dots: heads; start and end share one range",
        super::short_number(c.h)
    )];
    match (c.wall_radius, wall_shown) {
        (Some(r), true) => v.push(format!(
            "dashed: container wall, radius {}{}",
            super::short_number(r),
            if c.floor { "; grey: floor z = 0" } else { "" }
        )),
        (Some(r), false) => v.push(format!(
            "container wall at radius {} lies outside the view{}",
            super::short_number(r),
            if c.floor { "; grey: floor z = 0" } else { "" }
        )),
        (None, _) if c.floor => v.push("grey: floor z = 0; no container wall".into()),
        _ => {}
    }
    v
}

/// Draw `frames[k]` to `paths[k]`, all on the range [`common_bounds`] gives them.
pub(crate) fn snapshots(paths: &[&Path], frames: &[Frame<'_>], c: &Container) -> Result<()> {
    let all: Vec<&Tangle> = frames.iter().map(|f| f.tangle).collect();
    let (bounds, wall_shown) = common_bounds(&all, c);
    for (p, f) in paths.iter().zip(frames) {
        let s = scene(f, bounds, c, wall_shown);
        super::projection::render(
            p,
            &f.title,
            &s,
            &[View::Top, View::Side],
            (1500, 820),
            &notes(c, wall_shown, f.tangle.n_worms()),
        )?;
    }
    Ok(())
}

/// Name of the time unit of a run in `units` (lengths): the `paper` preset is in mm,
/// g, s; the authors' sets are in their simulation units.
pub(crate) fn time_unit(units: &str) -> &'static str {
    match units {
        "mm" | "um" | "cm" | "m" => "s",
        _ => "simulation time units",
    }
}

/// T_c over time (Fig. 3F / 4E), with T_c = 2 dashed.
pub(crate) fn contact_link_over_time(
    path: &Path,
    rows: &[(f64, f64)],
    contact_radius: f64,
    h: f64,
    units: &str,
) -> Result<()> {
    line_chart_with(
        path,
        &format!(
            "Total contact link per worm at r = h_eff = {} {units} ({:.2} h)",
            super::axis::tick_label(contact_radius),
            contact_radius / h
        ),
        &format!("time t ({})", time_unit(units)),
        "total contact link per worm T_c",
        &[("T_c".to_string(), rows.to_vec())],
        if rows.len() > 60 {
            Marks::Line
        } else {
            Marks::LineAndDots
        },
        &[(2.0, "T_c = 2".to_string())],
    )
}

/// One GIF frame: the top view of `f` on the fixed square `-ext..ext`, the wall and
/// heads drawn, as an RGB buffer of `size` pixels.
pub fn top_view_frame(f: &Frame<'_>, c: &Container, ext: f64, size: (u32, u32)) -> Result<Vec<u8>> {
    super::ensure_font();
    let mut buf = vec![255u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let bounds = Bounds {
            lo: [-ext, -ext, 0.0],
            hi: [ext, ext, 1.0],
        };
        let mut s = scene(f, bounds, c, true);
        s.floor = None;
        let (title, body) = root.split_vertically(30);
        title
            .draw(&Text::new(f.title.clone(), (10, 6), (FONT, 16)))
            .map_err(plot_err)?;
        let (bw, bh) = body.dim_in_pixel();
        let layout = Layout::new(&bounds, &[View::Top], (bw, bh));
        draw_panels(&body, &s, &layout)?;
        root.present().map_err(plot_err)?;
    }
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Tangle, Worm, P3};

    fn line(x0: f64, x1: f64, z: f64) -> Tangle {
        let w = Worm::new(
            0,
            (0..5)
                .map(|i| P3::new(x0 + (x1 - x0) * i as f64 / 4.0, 0.0, z))
                .collect(),
        );
        Tangle::new(vec![w], Some(0.3), "sim").unwrap()
    }

    #[test]
    fn start_and_end_share_the_union_of_their_boxes() {
        let (start, end) = (line(-2.0, 2.0, 1.0), line(5.0, 30.0, 4.0));
        let near = Container {
            floor: true,
            wall_radius: Some(35.0),
            h: 0.3,
        };
        let (b, wall) = common_bounds(&[&start, &end], &near);
        assert!(
            wall,
            "a wall 35 from the axis of worms reaching 30.6 is drawn"
        );
        assert!(b.lo[0] <= -35.0 && b.hi[0] >= 35.0 && b.hi[1] >= 35.0);
        assert!(
            b.lo[2] < 0.0 && b.lo[2] > -1.0,
            "a strip of floor: {:?}",
            b.lo
        );
        assert!(b.hi[2] >= 4.0);
        // A far wall (the 21-worm cluster's 135) is left out of the range.
        let far = Container {
            wall_radius: Some(135.0),
            ..near
        };
        let (b, wall) = common_bounds(&[&start, &end], &far);
        assert!(!wall);
        assert!(b.lo[0] > -3.0 && b.hi[0] < 31.0, "{b:?}");
        assert!(notes(&far, wall, 1)[1].contains("outside the view"));
    }
}

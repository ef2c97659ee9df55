//! A uniform cell grid over points: fixed-radius neighbour queries and filtered nearest
//! neighbour queries.
//!
//! Why a grid and not a k-d tree: the queries here have a known radius comparable to the
//! point spacing (correlation out to a few worm radii, the nearest other worm), points
//! of a tangle fill space fairly evenly, and a grid is exact, allocation-free per query
//! and has no degenerate cases (a k-d tree with fixed buckets can fail when many points
//! share a coordinate, which synthetic tangles of parallel worms do). Only occupied
//! cells are stored (a hash map from cell column to a run of sorted points), so a loose
//! tangle in a large container costs memory in proportion to its points.
//!
//! The same grid indexes segment midpoints for the pair table
//! ([`crate::topology::pairs`]) and for the generator's clearance queries
//! ([`crate::generate::closest_approach`]); only the generator's packing grid is separate,
//! because it must add and remove segments while worms grow, and this layout is built once.
//!
//! Queries visit candidates in an unspecified order; callers that need a canonical
//! order sort what they collect (see [`crate::geometry::correlation`]).

use crate::P3;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Multiplicative hash for integer cell keys (the default SipHash is several times
/// slower and its DoS resistance is irrelevant here).
#[derive(Default)]
struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(23) ^ x).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_i64(&mut self, x: i64) {
        self.write_u64(x as u64);
    }
}

type Key = (i64, i64, i64);

/// Points binned into cubic cells of side `cell`.
///
/// Layout: points are sorted by cell key `(kx, ky, kz)`, so the cells of one `(kx, ky)`
/// column are consecutive and a run of cells `kz0 ..= kz1` in a column is one
/// contiguous slice of points. A query is then one hash lookup per column and a tight
/// loop over contiguous coordinates, rather than a lookup per cell.
#[derive(Debug, Clone)]
pub struct CellGrid {
    cell: f64,
    inv: f64,
    /// Column `(kx, ky)` -> range of its cells in `cell_z` / `cell_start`.
    columns: HashMap<(i64, i64), (u32, u32), BuildHasherDefault<CellHasher>>,
    /// `kz` of every occupied cell, ascending within a column.
    cell_z: Vec<i64>,
    /// Key of every occupied cell, ascending (the order of `cell_z`).
    cell_keys: Vec<Key>,
    /// First position in `order` of every occupied cell, plus the total at the end.
    cell_start: Vec<u32>,
    /// Point indices sorted by cell, ascending within a cell.
    order: Vec<u32>,
    /// The points in `order`.
    sorted: Vec<P3>,
    points: Vec<P3>,
    lo: [i64; 3],
    hi: [i64; 3],
}

impl CellGrid {
    /// Bin `points` (finite coordinates) into cells of side `cell` (> 0).
    ///
    /// # Panics
    /// If `cell` is not a positive finite number or there are more than `u32::MAX`
    /// points; callers validate both.
    pub(crate) fn new(points: &[P3], cell: f64) -> Self {
        assert!(cell.is_finite() && cell > 0.0, "cell size must be positive");
        assert!(points.len() < u32::MAX as usize, "too many points");
        let inv = 1.0 / cell;
        let key = |p: &P3| -> Key {
            (
                (p.x * inv).floor() as i64,
                (p.y * inv).floor() as i64,
                (p.z * inv).floor() as i64,
            )
        };
        let mut keyed: Vec<(Key, u32)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (key(p), i as u32))
            .collect();
        keyed.sort_unstable();
        let mut columns: HashMap<(i64, i64), (u32, u32), BuildHasherDefault<CellHasher>> =
            HashMap::default();
        let mut cell_z = vec![];
        let mut cell_keys = vec![];
        let mut cell_start = vec![];
        let mut lo = [i64::MAX; 3];
        let mut hi = [i64::MIN; 3];
        let mut start = 0usize;
        while start < keyed.len() {
            let k = keyed[start].0;
            let mut end = start + 1;
            while end < keyed.len() && keyed[end].0 == k {
                end += 1;
            }
            let c = cell_z.len() as u32;
            columns
                .entry((k.0, k.1))
                .and_modify(|r| r.1 = c + 1)
                .or_insert((c, c + 1));
            cell_z.push(k.2);
            cell_keys.push(k);
            cell_start.push(start as u32);
            for (a, v) in [k.0, k.1, k.2].into_iter().enumerate() {
                lo[a] = lo[a].min(v);
                hi[a] = hi[a].max(v);
            }
            start = end;
        }
        cell_start.push(keyed.len() as u32);
        let order: Vec<u32> = keyed.into_iter().map(|(_, i)| i).collect();
        CellGrid {
            cell,
            inv,
            columns,
            cell_z,
            cell_keys,
            cell_start,
            sorted: order.iter().map(|&i| points[i as usize]).collect(),
            order,
            points: points.to_vec(),
            lo,
            hi,
        }
    }

    /// The indexed points, in their original order.
    pub fn points(&self) -> &[P3] {
        &self.points
    }

    /// Number of occupied cells.
    pub(crate) fn n_cells(&self) -> usize {
        self.cell_keys.len()
    }

    /// Integer key `(kx, ky, kz)` of occupied cell `c` (`floor(coordinate / cell)`).
    pub(crate) fn cell_key(&self, c: usize) -> (i64, i64, i64) {
        self.cell_keys[c]
    }

    /// The occupied cell with key `k`, if any.
    pub(crate) fn find_cell(&self, k: (i64, i64, i64)) -> Option<usize> {
        let &(c0, c1) = self.columns.get(&(k.0, k.1))?;
        let zs = &self.cell_z[c0 as usize..c1 as usize];
        zs.binary_search(&k.2).ok().map(|i| c0 as usize + i)
    }

    /// Positions of cell `c`'s points in [`Self::sorted_indices`].
    pub(crate) fn cell_positions(&self, c: usize) -> std::ops::Range<usize> {
        self.cell_start[c] as usize..self.cell_start[c + 1] as usize
    }

    /// Original indices of the points in cell order (ascending within a cell).
    pub(crate) fn sorted_indices(&self) -> &[u32] {
        &self.order
    }

    /// Positions in `order` of the points in cells `(kx, ky, z0 ..= z1)`.
    #[inline]
    fn z_run(&self, kx: i64, ky: i64, z0: i64, z1: i64) -> std::ops::Range<usize> {
        match self.columns.get(&(kx, ky)) {
            Some(&(c0, c1)) => self.run_in_column(c0, c1, z0, z1),
            None => 0..0,
        }
    }

    #[inline]
    fn run_in_column(&self, c0: u32, c1: u32, z0: i64, z1: i64) -> std::ops::Range<usize> {
        let (c0, c1) = (c0 as usize, c1 as usize);
        let zs = &self.cell_z[c0..c1];
        let a = c0 + zs.partition_point(|z| *z < z0);
        let b = c0 + zs.partition_point(|z| *z <= z1);
        self.cell_start[a] as usize..self.cell_start[b] as usize
    }

    /// Call `visit(index, squared_distance)` for every point with
    /// `|p - q|^2 <= r^2` (the squared distance as computed, `(p - q).norm_squared()`).
    pub(crate) fn for_each_within(&self, q: &P3, r: f64, mut visit: impl FnMut(usize, f64)) {
        if self.points.is_empty() || r.is_nan() || r < 0.0 {
            return;
        }
        let r2 = r * r;
        // Pad the cell range so that rounding in the key computation can never hide a
        // point that passes the exact test below.
        let rp = r * (1.0 + 1e-9) + 1e-300;
        let range = |c: f64, a: usize| -> (i64, i64) {
            let a0 = (((c - rp) * self.inv).floor() as i64).max(self.lo[a]);
            let a1 = (((c + rp) * self.inv).floor() as i64).min(self.hi[a]);
            (a0, a1)
        };
        let (x0, x1) = range(q.x, 0);
        let (y0, y1) = range(q.y, 1);
        let (z0, z1) = range(q.z, 2);
        if x0 > x1 || y0 > y1 || z0 > z1 {
            return;
        }
        let mut scan = |run: std::ops::Range<usize>| {
            for (p, &i) in self.sorted[run.clone()].iter().zip(&self.order[run]) {
                let d2 = (p - q).norm_squared();
                if d2 <= r2 {
                    visit(i as usize, d2);
                }
            }
        };
        let area = (x1 - x0 + 1) as f64 * (y1 - y0 + 1) as f64;
        if area > self.columns.len() as f64 {
            // Cheaper to look at every occupied column than at every column in range.
            for (&(kx, ky), &(c0, c1)) in &self.columns {
                if (x0..=x1).contains(&kx) && (y0..=y1).contains(&ky) {
                    scan(self.run_in_column(c0, c1, z0, z1));
                }
            }
            return;
        }
        for kx in x0..=x1 {
            for ky in y0..=y1 {
                scan(self.z_run(kx, ky, z0, z1));
            }
        }
    }

    /// The nearest point to `q` among those with `accept(index)`, as
    /// `(index, distance)`; ties go to the smaller index. `None` if no point is accepted.
    ///
    /// Searches shells of cells of growing Chebyshev radius around `q`'s cell and stops
    /// once no unvisited cell can hold a nearer point; falls back to a scan of all
    /// points when a shell would cost more than that.
    pub(crate) fn nearest_where(
        &self,
        q: &P3,
        accept: impl Fn(usize) -> bool,
    ) -> Option<(usize, f64)> {
        if self.points.is_empty() {
            return None;
        }
        let mut best: Option<(usize, f64)> = None; // (index, squared distance)
        let consider = |i: usize, best: &mut Option<(usize, f64)>| {
            if !accept(i) {
                return;
            }
            let d2 = (self.points[i] - q).norm_squared();
            match *best {
                Some((bi, bd)) if d2 > bd || (d2 == bd && i > bi) => {}
                _ => *best = Some((i, d2)),
            }
        };
        let c = (
            (q.x * self.inv).floor() as i64,
            (q.y * self.inv).floor() as i64,
            (q.z * self.inv).floor() as i64,
        );
        let n_cells = self.cell_z.len() as f64;
        for k in 0i64.. {
            if let Some((_, bd)) = best {
                // Unvisited cells are at least k cells away along some axis, so their
                // points are at least (k - 1) cells away from q.
                let reach = (k - 1).max(0) as f64 * self.cell;
                if bd.sqrt() < reach * (1.0 - 1e-12) {
                    break;
                }
            }
            let covers_all = c.0 - k <= self.lo[0]
                && c.0 + k >= self.hi[0]
                && c.1 - k <= self.lo[1]
                && c.1 + k >= self.hi[1]
                && c.2 - k <= self.lo[2]
                && c.2 + k >= self.hi[2];
            let side = (2 * k + 1) as f64;
            let shell_cells = side.powi(3) - (side - 2.0).max(0.0).powi(3);
            if shell_cells > n_cells {
                for i in 0..self.points.len() {
                    consider(i, &mut best);
                }
                break;
            }
            for dx in -k..=k {
                for dy in -k..=k {
                    let (kx, ky) = (c.0 + dx, c.1 + dy);
                    let mut visit = |run: std::ops::Range<usize>| {
                        for &i in &self.order[run] {
                            consider(i as usize, &mut best);
                        }
                    };
                    if dx.abs() == k || dy.abs() == k {
                        visit(self.z_run(kx, ky, c.2 - k, c.2 + k));
                    } else {
                        visit(self.z_run(kx, ky, c.2 - k, c.2 - k));
                        if k != 0 {
                            visit(self.z_run(kx, ky, c.2 + k, c.2 + k));
                        }
                    }
                }
            }
            if covers_all {
                break;
            }
        }
        best.map(|(i, d2)| (i, d2.sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng_for;
    use rand::Rng;

    fn cloud(n: usize, seed: u64, side: f64) -> Vec<P3> {
        let mut rng = rng_for(seed, 0);
        (0..n)
            .map(|_| {
                P3::new(
                    rng.gen_range(-side..side),
                    rng.gen_range(-side..side),
                    rng.gen_range(0.0..side),
                )
            })
            .collect()
    }

    #[test]
    fn within_matches_brute_force() {
        let pts = cloud(2000, 3, 5.0);
        for cell in [0.3, 1.0, 7.0] {
            let g = CellGrid::new(&pts, cell);
            for q in cloud(50, 4, 6.0) {
                for r in [0.0, 0.5, 1.7, 30.0] {
                    let mut got = vec![];
                    g.for_each_within(&q, r, |i, d2| got.push((i, d2)));
                    got.sort_by_key(|x| x.0);
                    let want: Vec<(usize, f64)> = pts
                        .iter()
                        .enumerate()
                        .map(|(i, p)| (i, (p - q).norm_squared()))
                        .filter(|(_, d2)| *d2 <= r * r)
                        .collect();
                    assert_eq!(got, want, "cell {cell} r {r}");
                }
            }
        }
    }

    #[test]
    fn nearest_where_matches_brute_force_including_far_queries() {
        let pts = cloud(1500, 5, 4.0);
        for cell in [0.25, 2.0] {
            let g = CellGrid::new(&pts, cell);
            let mut queries = cloud(40, 6, 5.0);
            queries.push(P3::new(100.0, -50.0, 30.0));
            for q in queries {
                let accept = |i: usize| i % 7 != 3;
                let got = g.nearest_where(&q, accept).unwrap();
                let want = pts
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| accept(*i))
                    .map(|(i, p)| (i, (p - q).norm()))
                    .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                    .unwrap();
                assert_eq!(got.0, want.0);
                assert!((got.1 - want.1).abs() <= 1e-15 * want.1);
            }
            assert!(g.nearest_where(&P3::zeros(), |_| false).is_none());
        }
    }
}

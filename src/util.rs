//! Small shared services: seeded random streams, progress bars and a union-find.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A random stream for item `stream` of a job seeded by `seed`.
///
/// Parallel work draws each item's numbers from its own stream, so results do not
/// depend on how rayon schedules items over threads.
pub fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// A progress bar on stderr, or nothing.
///
/// With the `progress` feature (part of `cli`, on by default) this is an indicatif bar,
/// which hides itself when stderr is not a terminal; without it every method does
/// nothing, so that the library builds without indicatif and the stages need not
/// know which it is. The bar only reports: results never depend on it.
#[derive(Clone)]
pub struct Progress {
    #[cfg(feature = "progress")]
    bar: indicatif::ProgressBar,
}

impl Progress {
    /// A bar that draws nothing (for callers that asked for no progress).
    pub(crate) fn hidden() -> Self {
        Progress {
            #[cfg(feature = "progress")]
            bar: indicatif::ProgressBar::hidden(),
        }
    }

    /// Count `n` more items done.
    pub(crate) fn inc(&self, n: u64) {
        #[cfg(feature = "progress")]
        self.bar.inc(n);
        #[cfg(not(feature = "progress"))]
        let _ = n;
    }

    /// Remove the bar from the terminal.
    pub(crate) fn finish_and_clear(&self) {
        #[cfg(feature = "progress")]
        self.bar.finish_and_clear();
    }
}

/// A progress bar of `len` items on stderr, labelled `message`.
pub(crate) fn progress(len: u64, message: &str) -> Progress {
    #[cfg(feature = "progress")]
    {
        let pb = indicatif::ProgressBar::with_draw_target(
            Some(len),
            indicatif::ProgressDrawTarget::stderr(),
        );
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg:>12} [{bar:40}] {pos}/{len} ({eta} left)",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        pb.set_message(message.to_string());
        Progress { bar: pb }
    }
    #[cfg(not(feature = "progress"))]
    {
        let _ = (len, message);
        Progress {}
    }
}

/// Disjoint sets over `0..n` (union-find with path halving).
///
/// Written once for the contact graph's components and the trace chaining of
/// `reconstruct::separate`, which each had their own. The lower index of two merged
/// roots stays the root, so a set's root is its smallest member; callers may rely on
/// that, though neither output depends on it.
#[derive(Debug, Clone)]
pub(crate) struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    /// `n` singleton sets.
    pub(crate) fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n).collect(),
        }
    }

    /// The root of `x`'s set.
    pub(crate) fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }

    /// Merge the sets of `a` and `b`; false when they were one set already.
    pub(crate) fn union(&mut self, a: usize, b: usize) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return false;
        }
        self.parent[ra.max(rb)] = ra.min(rb);
        true
    }

    /// Component labels `0..count` numbered by each set's first member in `0..n`, the
    /// size of each component, in label order.
    pub(crate) fn labels(&mut self) -> (Vec<usize>, Vec<usize>) {
        let n = self.parent.len();
        let mut label = vec![usize::MAX; n];
        let mut sizes = Vec::new();
        let component = (0..n)
            .map(|x| {
                let root = self.find(x);
                if label[root] == usize::MAX {
                    label[root] = sizes.len();
                    sizes.push(0);
                }
                sizes[label[root]] += 1;
                label[root]
            })
            .collect();
        (component, sizes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn union_find_labels_by_first_member() {
        let mut uf = UnionFind::new(7);
        assert!(uf.union(5, 2));
        assert!(uf.union(6, 0));
        assert!(uf.union(2, 3));
        assert!(!uf.union(3, 5));
        assert_eq!(uf.find(5), 2);
        assert_eq!(uf.find(6), 0);
        let (labels, sizes) = uf.labels();
        assert_eq!(labels, vec![0, 1, 2, 2, 3, 2, 0]);
        assert_eq!(sizes, vec![2, 1, 3, 1]);
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = rng_for(7, 3).gen();
        let b: u64 = rng_for(7, 3).gen();
        let c: u64 = rng_for(7, 4).gen();
        let d: u64 = rng_for(8, 3).gen();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}

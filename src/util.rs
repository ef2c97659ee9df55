//! Small shared services: seeded random streams and progress bars.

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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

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

//! Batch sweeps: one base scenario, axes of values for any of its keys, and every
//! combination run into its own folder, on all local cores, as a shard of a larger job, or
//! as a SLURM array; the runs' summaries gathered into one results table.
//!
//! # How it works
//! - [`plan`] reads the sweep file (unknown keys are errors, located like a scenario's),
//!   expands the axes (`product` or `zip`), applies each run's values to the base
//!   scenario's TOML table by their dotted paths and re-parses it with the scenario loader,
//!   so every run is validated, with the loader's own messages, before any run starts.
//!   A run's id is its index and a hash of its resolved scenario.
//! - [`run`] runs the runs not yet finished (resumable: a run whose folder holds a
//!   `summary.json` and a `scenario.toml` of the same hash is skipped) on `jobs` worker
//!   threads, each with its own rayon pool, through the same
//!   [`run_to_folder`](crate::run_folder::run_to_folder) as `covgrid run`.
//! - [`results`] writes `OUT/sweep.json` (the plan: axes and runs), rebuilds
//!   `OUT/results.csv` from the run folders, and draws `OUT/sweep.png`.
//! - [`slurm`] writes `OUT/sweep.sbatch` and `OUT/collect.sbatch` and submits them.
//!
//! See docs/SWEEPS.md.

pub mod plan;
pub mod results;
pub mod run;
pub mod slurm;

pub use plan::{load, parse, Axis, Combine, Run, Sweep};
pub use results::{collect, Collected};
pub use run::{run, SweepOptions, SweepReport};

/// Which runs shard `k` of `n` takes: those with `index % n == k`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Shard {
    /// Parses `K/N` with `0 <= K < N`.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| format!("expected K/N (such as 0/4), found {text:?}"))?;
        let k: usize = k
            .trim()
            .parse()
            .map_err(|_| format!("K in K/N must be a whole number, found {k:?}"))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("N in K/N must be a whole number, found {n:?}"))?;
        if n == 0 || k >= n {
            return Err(format!("K/N needs 0 <= K < N, found {k}/{n}"));
        }
        Ok(Shard { k, n })
    }

    /// Whether run `index` is this shard's.
    pub fn takes(&self, index: usize) -> bool {
        index % self.n == self.k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_parse() {
        assert_eq!(Shard::parse("1/3"), Ok(Shard { k: 1, n: 3 }));
        assert!(Shard::parse("3/3").is_err());
        assert!(Shard::parse("0/0").is_err());
        assert!(Shard::parse("1").is_err());
        assert!(Shard::parse("a/2").is_err());
        let s = Shard { k: 1, n: 3 };
        let taken: Vec<usize> = (0..8).filter(|&i| s.takes(i)).collect();
        assert_eq!(taken, vec![1, 4, 7]);
    }

    #[test]
    fn hash_and_id() {
        let a = plan::scenario_hash("a = 1\n");
        assert_eq!(a.len(), 12);
        assert_eq!(a, plan::scenario_hash("a = 1\n"));
        assert_ne!(a, plan::scenario_hash("a = 2\n"));
        assert_eq!(plan::run_id(7, 10, "abc"), "007-abc");
        assert_eq!(plan::run_id(7, 2000, "abc"), "0007-abc");
    }
}

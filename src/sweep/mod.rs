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
pub mod shard;
pub mod slurm;

pub use plan::{load, parse, Axis, Combine, Run, Sweep};
pub use results::{collect, Collected};
pub use run::{run, SweepOptions, SweepReport};
pub use shard::Shard;

#[cfg(test)]
mod tests {
    use super::*;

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

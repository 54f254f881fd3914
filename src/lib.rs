//! covgrid: coverage control for mobile sensing networks (Cortés, Martínez, Karataş,
//! Bullo) simulated on a density grid, on the GPU (WGSL compute through wgpu) or the CPU.
//!
//! # How it works
//! n vehicles descend the locational cost `H = Σ_i ∫_{V_i} f(|q − p_i|) φ(q) dq`, with
//! `|·|` the L2, L1 or L∞ norm (`metric`), φ built in, an expression in x, y and t
//! (`expr`) or an image, and f built in or an expression whose f' is derived. The
//! domain (a polygon with obstacles) is rasterized once into square cells; every iteration
//! each inside cell is assigned to its nearest vehicle (an exact discrete Voronoi diagram,
//! found by a sweep over rows on the CPU and through a bucket grid on the GPU, not by brute
//! force), per-vehicle mass, moments, cost and gradient are reduced exactly in fixed point,
//! and the CPU moves each vehicle by Lloyd's law or gradient descent, optionally with a
//! formation penalty (`formation`) and a speed limit. `docs/SCENARIOS.md` is the scenario
//! reference. See `docs/ARCHITECTURE.md` for the stages and the files that own them, and
//! `REFERENCE.md` (in `shared/`) for the discrete problem.
//!
//! # Example
//! ```
//! use std::path::Path;
//! use covgrid::backend::{create, BackendChoice};
//!
//! let text = r#"
//!     [domain]
//!     boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
//!     [grid]
//!     resolution = 64
//!     [vehicles]
//!     positions = [[0.3, 0.6]]
//! "#;
//! let s = covgrid::scenario::parse(text, Path::new("inline.toml"))?;
//! let (mut backend, _) = create(BackendChoice::Cpu, &s.problem, s.positions.len())?;
//! let result = covgrid::simulation::simulate(&s, backend.as_mut(), &mut ())?;
//! // One vehicle in the unit square ends at its centre, with H = (1/6)(1 − 1/64²).
//! assert!((result.positions[0] - glam::DVec2::splat(0.5)).length() < 1e-12);
//! assert!((result.final_cost - (1.0 - 1.0 / 4096.0) / 6.0).abs() < 1e-12);
//! # Ok::<(), covgrid::Error>(())
//! ```

pub mod backend;
pub mod bench;
pub mod buckets;
pub mod control;
pub mod cost;
pub mod cpu;
pub mod density;
pub mod error;
pub mod exact;
pub mod expr;
pub mod fixed;
pub mod formation;
pub mod geometry;
pub mod gpu;
pub mod grid;
pub mod metric;
pub mod neighbors;
pub mod output;
pub mod problem;
pub mod render;
pub mod rng;
pub mod run_folder;
pub mod scenario;
pub mod shader_data;
pub mod simulation;
pub mod sweep;
pub mod voronoi;

pub use error::{Error, Result};

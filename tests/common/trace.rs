//! Whole runs as bits, and the first difference between two: the comparator of the tests
//! that run the same scenario two ways (`tests/gpuresident.rs`, `tests/gpubatch.rs`), with
//! their scenarios and the integer paths they run on.

use covgrid::backend::{Backend, CellIntegrals};
use covgrid::gpu::pipelines::IntPath;
use covgrid::gpu::Gpu;
use covgrid::scenario::Scenario;
use covgrid::simulation::{IterationState, Need, Observer, RunResult};

/// The integer paths `gpu` runs: the emulated one, and the native one where it has it.
pub fn paths(gpu: &Gpu) -> Vec<IntPath> {
    let mut list = vec![IntPath::Emulated];
    if gpu.has_int64() {
        list.push(IntPath::Native);
    }
    list
}

/// A non-convex domain with an obstacle, `n` vehicles, and these tables' bodies.
pub fn case(control: &str, density: &str, cost: &str, n: u32) -> Scenario {
    super::scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.5, 0.0], [1.5, 0.4], [0.7, 0.5], [0.9, 1.0], [0.0, 1.1]]\nobstacles = [[[0.2, 0.2], [0.4, 0.2], [0.3, 0.4]]]\n[grid]\nresolution = 96\n[density]\n{density}\n[cost]\n{cost}\n[control]\n{control}\n[vehicles]\ncount = {n}\nseed = 7\n"
    ))
}

/// The laws the device updates, each as `[control]`, `[density]` and `[cost]` bodies with
/// `iterations` and no tolerance: Lloyd over a Gaussian, the gradient law under a power
/// cost, and Lloyd over a density that moves (each evaluation at its own t = k·dt).
pub fn law_cases(iterations: u32) -> [(String, &'static str, &'static str); 3] {
    [
        (
            format!("law = \"lloyd\"\ngain = 0.9\niterations = {iterations}\ntolerance = 0.0"),
            "kind = \"gaussian\"\ncomponents = [{ center = [0.5, 0.3], sigma = 0.3, weight = 1.0 }]",
            "kind = \"squared\"",
        ),
        (
            format!("law = \"gradient\"\ndt = 1.0\niterations = {iterations}\ntolerance = 0.0"),
            "kind = \"uniform\"",
            "kind = \"power\"\nexponent = 3.0",
        ),
        (
            format!("law = \"lloyd\"\ndt = 0.05\niterations = {iterations}\ntolerance = 0.0"),
            "kind = \"expression\"\nexpr = \"1 + 0.5 * sin(3 * x + t)\"",
            "kind = \"squared\"",
        ),
    ]
}

/// Every iteration a run reported, as bits.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    pub rows: Vec<Row>,
    /// Iterations at which the trace reads the backend's owner grid, as a frame would
    /// (`Need::Backend`); none by default.
    pub frames: Vec<u32>,
    /// Whether the trace reads only each iteration's status (`Need::Status`: its rows'
    /// positions and sums left empty).
    pub status_only: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub iteration: u32,
    pub positions: Vec<[u64; 2]>,
    pub cost: u64,
    pub max_step: u64,
    pub sums: Vec<[u64; 7]>,
    /// The owner grid, at the iterations of `Trace::frames`.
    pub owners: Option<Vec<u32>>,
}

pub fn sum_bits(s: &CellIntegrals) -> [u64; 7] {
    [
        s.mass.to_bits(),
        s.centroid.x.to_bits(),
        s.centroid.y.to_bits(),
        s.cost.to_bits(),
        s.gradient.x.to_bits(),
        s.gradient.y.to_bits(),
        u64::from(s.cells),
    ]
}

impl Observer for Trace {
    fn iteration(&mut self, s: &IterationState, b: &mut dyn Backend) -> covgrid::Result<()> {
        let owners = if self.frames.contains(&s.iteration) {
            Some(b.owners()?)
        } else {
            None
        };
        let (positions, sums) = if self.status_only {
            (Vec::new(), Vec::new())
        } else {
            let d = s.detail()?;
            (
                d.positions
                    .iter()
                    .map(|p| [p.x.to_bits(), p.y.to_bits()])
                    .collect(),
                d.sums.iter().map(sum_bits).collect(),
            )
        };
        self.rows.push(Row {
            iteration: s.iteration,
            positions,
            cost: s.cost.to_bits(),
            max_step: s.max_step.to_bits(),
            sums,
            owners,
        });
        Ok(())
    }

    fn need(&self, iteration: u32) -> Need {
        if self.frames.contains(&iteration) {
            Need::Backend
        } else if self.status_only {
            Need::Status
        } else {
            Need::Sums
        }
    }
}

impl Trace {
    /// This trace as a status-only one reads it: positions and sums left out.
    pub fn statuses(&self) -> Trace {
        Trace {
            rows: self
                .rows
                .iter()
                .map(|r| Row {
                    positions: Vec::new(),
                    sums: Vec::new(),
                    ..r.clone()
                })
                .collect(),
            frames: self.frames.clone(),
            status_only: true,
        }
    }
}

/// The first difference between two traces and their results, or `None` when they are
/// the same bits.
pub fn first_difference(a: &(Trace, RunResult), b: &(Trace, RunResult)) -> Option<String> {
    let ((ta, ra), (tb, rb)) = (a, b);
    if ta.rows.len() != tb.rows.len() {
        return Some(format!(
            "{} iterations reported against {}",
            ta.rows.len(),
            tb.rows.len()
        ));
    }
    for (x, y) in ta.rows.iter().zip(&tb.rows) {
        let k = x.iteration;
        if x.iteration != y.iteration {
            return Some(format!("iteration {} against {}", x.iteration, y.iteration));
        }
        if let Some(v) = (0..x.positions.len()).find(|&v| x.positions[v] != y.positions[v]) {
            return Some(format!("iteration {k}: vehicle {v}'s position differs"));
        }
        if x.positions.len() != y.positions.len() {
            return Some(format!("iteration {k}: vehicle counts differ"));
        }
        if x.max_step != y.max_step {
            return Some(format!("iteration {k}: the largest step differs"));
        }
        if x.cost != y.cost {
            return Some(format!("iteration {k}: the cost differs"));
        }
        if let Some(v) = (0..x.sums.len()).find(|&v| x.sums.get(v) != y.sums.get(v)) {
            return Some(format!("iteration {k}: vehicle {v}'s sums differ"));
        }
        if x.sums.len() != y.sums.len() {
            return Some(format!("iteration {k}: sum counts differ"));
        }
        if x.owners != y.owners {
            return Some(format!("iteration {k}: the owner grids differ"));
        }
    }
    let same_result = ra.iterations == rb.iterations
        && ra.evaluations == rb.evaluations
        && ra.stopped == rb.stopped
        && ra.converged == rb.converged
        && ra.final_cost.to_bits() == rb.final_cost.to_bits()
        && ra.positions.len() == rb.positions.len()
        && ra
            .positions
            .iter()
            .zip(&rb.positions)
            .all(|(p, q)| p.x.to_bits() == q.x.to_bits() && p.y.to_bits() == q.y.to_bits())
        && ra
            .sums
            .iter()
            .map(sum_bits)
            .eq(rb.sums.iter().map(sum_bits));
    (!same_result).then(|| {
        format!(
            "results differ: {} iterations ({:?}) against {} ({:?})",
            ra.iterations, ra.stopped, rb.iterations, rb.stopped
        )
    })
}

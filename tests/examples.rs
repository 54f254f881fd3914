//! Every scenario in `examples/` loads, and its first iterations run on every backend
//! with finite results and the same sums on both.

mod common;

use covgrid::simulation::simulate;

use common::{compare_sums, on_every_backend};

#[test]
fn every_example_loads_and_runs() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 8, "examples: {names:?}");
    for path in names {
        let mut s = covgrid::scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
        // The seed's figures and the obstacle example have 16 vehicles, as the README says.
        let stem = path
            .file_stem()
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        if ["paper-fig2", "paper-fig3", "obstacles"].contains(&stem) {
            assert_eq!(s.positions.len(), 16, "{stem}");
        }
        let g = &s.problem.grid;
        let size = f64::from(g.width.max(g.height)) * g.cell_size;
        let mut first: Option<Vec<covgrid::backend::CellIntegrals>> = None;
        for iterations in [0, 3] {
            s.file.control.iterations = iterations;
            on_every_backend(
                "every_example_loads_and_runs",
                &s.problem,
                s.positions.len(),
                |kind, b| {
                    let r = simulate(&s, b, &mut ())
                        .unwrap_or_else(|e| panic!("{}: {kind:?}: {e}", path.display()));
                    assert!(r.final_cost.is_finite() && r.positions.iter().all(|p| p.is_finite()));
                    if iterations > 0 {
                        return;
                    }
                    // The start, evaluated by both backends.
                    match &first {
                        None => first = Some(r.sums),
                        Some(cpu) => compare_sums(&r.sums, cpu, size, 1e-6)
                            .unwrap_or_else(|e| panic!("{}: {e}", path.display())),
                    }
                },
            );
        }
    }
}

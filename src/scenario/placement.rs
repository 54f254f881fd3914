//! The vehicles' start positions: the listed ones checked against the domain, or `count`
//! placed at random over the domain or in a disc, from the file's seed; all snapped to the
//! lattice.

use glam::DVec2;

use crate::error::{self, number, Result};
use crate::geometry;
use crate::problem::{Placement, Problem};
use crate::rng::SplitMix64;

use super::locate::{FieldStep, Validator};
use super::schema::{Init, VehicleSpec};

impl Validator<'_> {
    pub(super) fn vehicles(&self, spec: &VehicleSpec, problem: &Problem) -> Result<Vec<DVec2>> {
        let at = |field: &'static str| [FieldStep::Key("vehicles"), FieldStep::Key(field)];
        let grid = &problem.grid;
        match (&spec.positions, spec.count) {
            (Some(_), Some(_)) => {
                Err(self.invalid(&at("count"), "give either positions or count, not both"))
            }
            (None, None) => Err(self.invalid(
                &[FieldStep::Key("vehicles")],
                "missing key: give positions or count",
            )),
            (Some(list), None) => {
                if list.is_empty() {
                    return Err(self.invalid(&at("positions"), "needs at least one vehicle"));
                }
                if spec.init.is_some() || spec.center.is_some() || spec.radius.is_some() {
                    return Err(self.invalid(
                        &at("positions"),
                        "init, center and radius go with count, not positions",
                    ));
                }
                list.iter()
                    .enumerate()
                    .map(|(k, &p)| {
                        let steps = [
                            FieldStep::Key("vehicles"),
                            FieldStep::Key("positions"),
                            FieldStep::Index(k),
                        ];
                        let p = DVec2::from(p);
                        match problem.locate(p) {
                            Placement::Inside => Ok(grid.snapped(p)),
                            Placement::Outside => Err(self.invalid(
                                &steps,
                                format!(
                                    "vehicle {k} at ({}, {}) is outside the domain",
                                    number(p.x),
                                    number(p.y)
                                ),
                            )),
                            Placement::InObstacle(o) => Err(self.invalid(
                                &steps,
                                format!(
                                    "vehicle {k} at ({}, {}) is inside obstacle {o}",
                                    number(p.x),
                                    number(p.y)
                                ),
                            )),
                        }
                    })
                    .collect()
            }
            (None, Some(count)) => {
                if count == 0 {
                    return Err(self.invalid(&at("count"), "must be at least 1"));
                }
                // More vehicles than cells leaves some owning nothing, and an unbounded count
                // would try to allocate (and place) billions of vehicles.
                if u64::from(count) > problem.cells_inside() {
                    return Err(self.invalid(
                        &at("count"),
                        format!(
                            "{count} vehicles but only {} inside the domain; lower it or raise grid.resolution",
                            error::count(problem.cells_inside(), "cell", "cells")
                        ),
                    ));
                }
                let mut rng = SplitMix64::new(spec.seed);
                let (lo, hi) = geometry::bounding_box(&problem.boundary);
                let (centre, radius) = match spec.init.unwrap_or(Init::Random) {
                    Init::Random => {
                        if spec.center.is_some() || spec.radius.is_some() {
                            return Err(self.invalid(
                                &at("init"),
                                "center and radius need init = \"cluster\"",
                            ));
                        }
                        (None, 0.0)
                    }
                    Init::Cluster => {
                        let centre = DVec2::from(spec.center.ok_or_else(|| {
                            self.invalid(
                                &at("center"),
                                "missing key: init = \"cluster\" needs center",
                            )
                        })?);
                        let radius = spec.radius.ok_or_else(|| {
                            self.invalid(
                                &at("radius"),
                                "missing key: init = \"cluster\" needs radius",
                            )
                        })?;
                        if radius <= 0.0 {
                            return Err(self.invalid(
                                &at("radius"),
                                format!("must be positive, got {}", number(radius)),
                            ));
                        }
                        if problem.locate(centre) != Placement::Inside {
                            return Err(self.invalid(
                                &at("center"),
                                "the cluster's center is not in the domain",
                            ));
                        }
                        (Some(centre), radius)
                    }
                };
                let tries = 10_000u64.max(u64::from(count) * 1000);
                let mut positions = Vec::with_capacity(count as usize);
                for _ in 0..tries {
                    if positions.len() == count as usize {
                        break;
                    }
                    let p = match centre {
                        None => lo + (hi - lo) * DVec2::new(rng.next_f64(), rng.next_f64()),
                        Some(c) => {
                            let angle = std::f64::consts::TAU * rng.next_f64();
                            let r = radius * rng.next_f64().sqrt();
                            c + r * DVec2::new(angle.cos(), angle.sin())
                        }
                    };
                    if problem.locate(p) == Placement::Inside {
                        positions.push(grid.snapped(p));
                    }
                }
                if positions.len() < count as usize {
                    return Err(self.invalid(
                        &at("count"),
                        "could not place the vehicles inside the domain",
                    ));
                }
                Ok(positions)
            }
        }
    }
}

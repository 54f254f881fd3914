//! The checks of single fields and tables that deserializing cannot make: ranges, the
//! lengths of points, names, formation pairs. Each error names its field
//! ([`Validator::invalid`]).

use crate::control::ControlSpec;
use crate::cost::Cost;
use crate::density::Density;
use crate::error::{self, number, Result};
use crate::formation::Formation;
use crate::render::options::{OutputSpec, FRAME_SIZE_RANGE};
use toml::de::DeValue;

use super::locate::{FieldStep, Validator};

/// Largest world coordinate, centre, distance or displacement accepted: the backends
/// square world lengths in `f32` (up to about 3.4e38), so lengths stay below 1e18.
pub const WORLD_LIMIT: f64 = 1e18;
/// Largest `dt` and `dt × iterations`: t = iteration · dt is an `f32` in the shaders.
pub const TIME_LIMIT: f64 = 1e30;
/// Smallest `dt`: the formation step weighs vehicles by 1/(2 dt).
pub const DT_MIN: f64 = 1e-30;
/// Largest exponential `rate`: it is an `f32` in the shaders.
pub const RATE_LIMIT: f64 = 1e38;
/// Smallest Gaussian `sigma`: 1/(2 sigma²) is an `f32` in the shaders.
pub const SIGMA_MIN: f64 = 1e-19;
/// Range of cell size / `scale` of the exponential cost: an `f32` factor of the kernels.
pub const SCALE_RATIO: (f64, f64) = (1e-30, 1e30);

/// Fields that hold points (`*`: every element). serde fills a `[f64; 2]` from the first
/// two items of a longer array without complaint, so their lengths are checked on the tree.
const POINT_FIELDS: &[&[&str]] = &[
    &["domain", "boundary", "*"],
    &["domain", "obstacles", "*", "*"],
    &["vehicles", "positions", "*"],
    &["vehicles", "center"],
    &["density", "center"],
    &["density", "components", "*", "center"],
    &["density", "components", "*", "velocity"],
];

impl Validator<'_> {
    /// Every point has exactly two coordinates.
    pub(super) fn points(&self) -> Result<()> {
        for pattern in POINT_FIELDS {
            self.points_at(self.tree, pattern, &mut Vec::new())?;
        }
        Ok(())
    }

    fn points_at<'s>(
        &self,
        node: &DeValue,
        pattern: &[&'s str],
        steps: &mut Vec<FieldStep<'s>>,
    ) -> Result<()> {
        match pattern.split_first() {
            None => match node {
                DeValue::Array(items) if items.len() != 2 => Err(self.invalid(
                    steps,
                    format!("a point has 2 coordinates, got {}", items.len()),
                )),
                _ => Ok(()),
            },
            Some((&"*", rest)) => {
                if let DeValue::Array(items) = node {
                    for (k, item) in items.iter().enumerate() {
                        steps.push(FieldStep::Index(k));
                        self.points_at(item.get_ref(), rest, steps)?;
                        steps.pop();
                    }
                }
                Ok(())
            }
            Some((key, rest)) => {
                if let Some(child) = node.get(*key) {
                    steps.push(FieldStep::Key(key));
                    self.points_at(child.get_ref(), rest, steps)?;
                    steps.pop();
                }
                Ok(())
            }
        }
    }

    /// A world point (a density centre) within [`WORLD_LIMIT`].
    fn world_point(&self, steps: &[FieldStep], p: [f64; 2]) -> Result<()> {
        if p[0].abs().max(p[1].abs()) > WORLD_LIMIT {
            return Err(self.invalid(
                steps,
                format!("must lie within {WORLD_LIMIT:e} of the origin: the backends square world lengths in f32"),
            ));
        }
        Ok(())
    }

    /// φ's parameters; `horizon` is the last time, dt × iterations.
    pub(super) fn density(&self, density: &Density, horizon: f64) -> Result<()> {
        let at = |field: &'static str| [FieldStep::Key("density"), FieldStep::Key(field)];
        match density {
            Density::Uniform => {}
            Density::Gaussian { components } => {
                if components.is_empty() {
                    return Err(self.invalid(&at("components"), "needs at least one component"));
                }
                let mut total = 0.0f64;
                for (k, c) in components.iter().enumerate() {
                    let at = |field| {
                        [
                            FieldStep::Key("density"),
                            FieldStep::Key("components"),
                            FieldStep::Index(k),
                            FieldStep::Key(field),
                        ]
                    };
                    if c.sigma <= 0.0 {
                        return Err(self.invalid(
                            &at("sigma"),
                            format!("must be positive, got {}", number(c.sigma)),
                        ));
                    }
                    if c.sigma < SIGMA_MIN {
                        return Err(self.invalid(
                            &at("sigma"),
                            format!(
                                "must be at least {SIGMA_MIN:e} (1/(2 sigma²) is an f32), got {}",
                                number(c.sigma)
                            ),
                        ));
                    }
                    if c.weight < 0.0 {
                        return Err(self.invalid(
                            &at("weight"),
                            format!("must not be negative, got {}", number(c.weight)),
                        ));
                    }
                    total += c.weight;
                    if !total.is_finite() {
                        return Err(self.invalid(
                            &at("weight"),
                            "the weights add up to more than an f64 holds; only their ratios matter, so scale them down",
                        ));
                    }
                    self.world_point(&at("center"), c.center)?;
                    let speed = c.velocity[0].abs().max(c.velocity[1].abs());
                    if speed * horizon.max(1.0) > WORLD_LIMIT {
                        return Err(self.invalid(
                            &at("velocity"),
                            format!(
                                "moves the centre farther than {WORLD_LIMIT:e} by t = dt × iterations = {}; lower it",
                                number(horizon)
                            ),
                        ));
                    }
                }
                if components.iter().all(|c| c.weight == 0.0) {
                    return Err(self.invalid(
                        &at("components"),
                        "all weights are zero: the density vanishes",
                    ));
                }
            }
            Density::Exponential { rate, center } => {
                if *rate < 0.0 {
                    return Err(self.invalid(
                        &at("rate"),
                        format!("must not be negative, got {}", number(*rate)),
                    ));
                }
                if *rate > RATE_LIMIT {
                    return Err(self.invalid(
                        &at("rate"),
                        format!(
                            "must be at most {RATE_LIMIT:e} (it is an f32 in the shaders), got {}",
                            number(*rate)
                        ),
                    ));
                }
                self.world_point(&at("center"), *center)?;
            }
            Density::Expression { .. } => {}
            Density::Image { gamma, .. } => {
                if *gamma <= 0.0 {
                    return Err(self.invalid(
                        &at("gamma"),
                        format!("must be positive, got {}", number(*gamma)),
                    ));
                }
            }
        }
        Ok(())
    }

    pub(super) fn formation(&self, f: &Formation, vehicles: usize) -> Result<()> {
        let top = |field: &'static str| [FieldStep::Key("formation"), FieldStep::Key(field)];
        if f.lambda < 0.0 {
            return Err(self.invalid(
                &top("lambda"),
                format!("must not be negative, got {}", number(f.lambda)),
            ));
        }
        if f.pairs.is_empty() {
            return Err(self.invalid(&top("pairs"), "needs at least one pair"));
        }
        let mut seen = std::collections::HashMap::new();
        for (k, p) in f.pairs.iter().enumerate() {
            let at = |field: &'static str| {
                [
                    FieldStep::Key("formation"),
                    FieldStep::Key("pairs"),
                    FieldStep::Index(k),
                    FieldStep::Key(field),
                ]
            };
            for (field, v) in [("i", p.i), ("j", p.j)] {
                if v as usize >= vehicles {
                    return Err(self.invalid(
                        &at(field),
                        format!(
                            "vehicle {v} does not exist: there {} {}",
                            if vehicles == 1 { "is" } else { "are" },
                            error::count(vehicles as u64, "vehicle", "vehicles")
                        ),
                    ));
                }
            }
            if p.i == p.j {
                return Err(self.invalid(&at("j"), "a pair needs two different vehicles"));
            }
            if let Some(first) = seen.insert((p.i.min(p.j), p.i.max(p.j)), k) {
                return Err(self.invalid(
                    &at("j"),
                    format!(
                        "vehicles {} and {} are already paired in formation.pairs[{first}]",
                        p.i, p.j
                    ),
                ));
            }
            if p.distance < 0.0 {
                return Err(self.invalid(
                    &at("distance"),
                    format!("must not be negative, got {}", number(p.distance)),
                ));
            }
            if p.distance > WORLD_LIMIT {
                return Err(self.invalid(
                    &at("distance"),
                    format!(
                        "must be at most {WORLD_LIMIT:e} (the backends square world lengths in f32), got {}",
                        number(p.distance)
                    ),
                ));
            }
            if p.weight < 0.0 {
                return Err(self.invalid(
                    &at("weight"),
                    format!("must not be negative, got {}", number(p.weight)),
                ));
            }
        }
        Ok(())
    }

    /// f's parameters for cell size `h`.
    pub(super) fn cost(&self, cost: &Cost, h: f64) -> Result<()> {
        match *cost {
            Cost::Exponential { scale } if scale <= 0.0 => Err(self.invalid(
                &[FieldStep::Key("cost"), FieldStep::Key("scale")],
                format!("must be positive, got {}", number(scale)),
            )),
            Cost::Exponential { scale } if !(SCALE_RATIO.0..=SCALE_RATIO.1).contains(&(h / scale)) => {
                Err(self.invalid(
                    &[FieldStep::Key("cost"), FieldStep::Key("scale")],
                    format!(
                        "must be between {} and {} for cells of {} (cell size / scale is an f32 factor of the cost), got {}",
                        number(h / SCALE_RATIO.1),
                        number(h / SCALE_RATIO.0),
                        number(h),
                        number(scale)
                    ),
                ))
            }
            Cost::Power { exponent } if exponent <= 0.0 => Err(self.invalid(
                &[FieldStep::Key("cost"), FieldStep::Key("exponent")],
                format!("must be positive, got {exponent}"),
            )),
            _ => Ok(()),
        }
    }

    pub(super) fn control(&self, c: &ControlSpec) -> Result<()> {
        let at = |field: &'static str| [FieldStep::Key("control"), FieldStep::Key(field)];
        if !(c.gain > 0.0 && c.gain < 2.0) {
            return Err(self.invalid(
                &at("gain"),
                format!("must be in (0, 2), got {}", number(c.gain)),
            ));
        }
        if c.dt <= 0.0 {
            return Err(self.invalid(&at("dt"), format!("must be positive, got {}", number(c.dt))));
        }
        if !(DT_MIN..=TIME_LIMIT).contains(&c.dt) {
            return Err(self.invalid(
                &at("dt"),
                format!(
                    "must be between {DT_MIN:e} and {TIME_LIMIT:e} (t = iteration × dt is an f32 in the shaders), got {}",
                    number(c.dt)
                ),
            ));
        }
        let horizon = c.dt * f64::from(c.iterations);
        if horizon > TIME_LIMIT {
            return Err(self.invalid(
                &at("dt"),
                format!(
                    "dt × iterations = {} exceeds {TIME_LIMIT:e}: t = iteration × dt is an f32 in the shaders; lower dt or iterations",
                    number(horizon)
                ),
            ));
        }
        if c.tolerance < 0.0 {
            return Err(self.invalid(
                &at("tolerance"),
                format!("must not be negative, got {}", number(c.tolerance)),
            ));
        }
        if let Some(v) = c.max_speed {
            if v <= 0.0 {
                return Err(self.invalid(
                    &at("max_speed"),
                    format!("must be positive, got {}", number(v)),
                ));
            }
        }
        Ok(())
    }

    /// `name` names the output folder `covgrid-out/<name>`: a plain file name (letters,
    /// digits, '-', '_', '.'; not empty, not "." or ".."), so that it stays inside.
    pub(super) fn name(&self, name: &str) -> Result<()> {
        let plain = |c: char| c.is_alphanumeric() || matches!(c, '-' | '_' | '.');
        if name.is_empty() || name == "." || name == ".." || !name.chars().all(plain) {
            let whose = if self.tree.get("name").is_some() {
                ""
            } else {
                " (the file's stem; set `name`)"
            };
            return Err(self.invalid(
                &[FieldStep::Key("name")],
                format!(
                    "{name:?}{whose} is not a plain file name: letters, digits, '-', '_' and '.', not empty, \".\" or \"..\""
                ),
            ));
        }
        Ok(())
    }

    /// Keys beside `kind` in a `[density]` or `[cost]` table whose kind takes none
    /// (`uniform`; `squared`, `distance`): serde ignores them in an internally tagged
    /// enum's unit variants, so they are refused here, as every unknown key is.
    pub(super) fn no_keys_beside_a_plain_kind(&self, density: &Density, cost: &Cost) -> Result<()> {
        let plain = [
            (
                "density",
                matches!(density, Density::Uniform).then_some("uniform"),
            ),
            (
                "cost",
                match cost {
                    Cost::Squared => Some("squared"),
                    Cost::Distance => Some("distance"),
                    _ => None,
                },
            ),
        ];
        for (table, kind) in plain {
            let (Some(kind), Some(node)) = (kind, self.tree.get(table)) else {
                continue;
            };
            let DeValue::Table(t) = node.get_ref() else {
                continue;
            };
            if let Some((key, _)) = t.iter().find(|(k, _)| k.get_ref() != "kind") {
                return Err(error::Error::Parse {
                    path: self.path.to_path_buf(),
                    location: Some(crate::error::Location::from_offset(
                        self.text,
                        key.span().start,
                    )),
                    message: format!(
                        "{table}.{}: unknown key: kind = \"{kind}\" takes no other keys",
                        error::clip(key.get_ref())
                    ),
                });
            }
        }
        Ok(())
    }

    pub(super) fn output(&self, o: &OutputSpec) -> Result<()> {
        if !FRAME_SIZE_RANGE.contains(&o.frame_size) {
            return Err(self.invalid(
                &[FieldStep::Key("output"), FieldStep::Key("frame_size")],
                format!(
                    "must be between {} and {} pixels, got {}",
                    FRAME_SIZE_RANGE.start(),
                    FRAME_SIZE_RANGE.end(),
                    o.frame_size
                ),
            ));
        }
        Ok(())
    }
}

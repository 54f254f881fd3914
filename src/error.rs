//! The library's error type: one variant per way a run can fail.
//!
//! Input errors name the file and the field (and the line and column where the TOML
//! parser or a spanned field gives them). The binary maps [`Error::exit_code`] to the
//! process status: 2 for bad input, 3 when a GPU was asked for and none exists, 1 otherwise.

use std::fmt;
use std::path::PathBuf;

/// A line and column in a scenario file, both counted from 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    pub line: usize,
    pub column: usize,
}

impl Location {
    /// The line and column of byte `offset` in `text`.
    pub fn from_offset(text: &str, offset: usize) -> Self {
        let before = &text[..offset.min(text.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        Location { line, column }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

fn at(location: &Option<Location>) -> String {
    location.map_or(String::new(), |l| format!(":{l}"))
}

/// Everything that can go wrong in covgrid.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An input file (scenario, density image) could not be read. The I/O error is the
    /// [`source`](std::error::Error::source), not part of the message, so that a printed
    /// chain (`{:#}`) names it once.
    #[error("{}: cannot read", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// An output file could not be written (the I/O error is the source, as for `Read`).
    #[error("{}: cannot write", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The scenario file is not valid TOML, has an unknown or missing key, or a value of the
    /// wrong type.
    #[error("{}{}: {message}", path.display(), at(location))]
    Parse {
        path: PathBuf,
        location: Option<Location>,
        message: String,
    },

    /// A field parsed but its value is unusable (a self-intersecting polygon, a vehicle
    /// outside the domain, a non-finite number, ...).
    #[error("{}{}: {field}: {message}", path.display(), at(location))]
    Invalid {
        path: PathBuf,
        field: String,
        location: Option<Location>,
        message: String,
    },

    /// A run's output file that `covgrid render` reads back (`summary.json`, `cost.csv`,
    /// `trajectory.csv`) is malformed or disagrees with the others; `line` is counted from 1.
    #[error("{}{}: {message}", path.display(), line.map_or(String::new(), |l| format!(":{l}")))]
    Corrupt {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },

    /// An expression (`density.expr`, `cost.expr`) does not parse, names something unknown,
    /// or has a constant part that is not finite. `offset` is a byte offset into the
    /// expression and `column` the character column (from 1) it names.
    #[error("{message} at column {column}")]
    Expression {
        message: String,
        offset: usize,
        column: usize,
    },

    /// The density is negative or not finite on a counted cell, found while running (a
    /// time-varying density can turn bad after the scenario was checked at t = 0).
    #[error("{0}")]
    Density(String),

    /// A cell's cost or its derivative is negative, not finite, or past the range the
    /// exact sums were sized for, found while running (an expression cost between its
    /// samples, a density that grew in time).
    #[error("{0}")]
    Cost(String),

    /// A world-unit result is not finite (never expected: the sums' ranges are chosen so
    /// that it cannot happen; reported rather than written).
    #[error("a result is not finite: {0}")]
    NotFinite(String),

    /// `--backend gpu` was asked for and no adapter was found (or none matched
    /// `WGPU_ADAPTER_NAME`).
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),

    /// The GPU failed: a shader or validation error, a lost device, a failed mapping.
    #[error("GPU error: {0}")]
    Gpu(String),

    /// The problem exceeds what the chosen backend can hold (grid or vehicle count beyond
    /// the adapter's limits).
    #[error("too large: {0}")]
    TooLarge(String),
}

impl Error {
    /// The process exit status the binary uses for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Parse { .. } | Error::Invalid { .. } | Error::TooLarge(_) => 2,
            Error::Read { .. } | Error::Corrupt { .. } => 2,
            Error::Expression { .. } | Error::Density(_) | Error::Cost(_) => 2,
            Error::NoAdapter(_) => 3,
            Error::Write { .. } | Error::Gpu(_) | Error::NotFinite(_) => 1,
        }
    }
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

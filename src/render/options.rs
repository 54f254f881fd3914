//! The `[output]` table of a scenario: what a run draws (frames, their size, the colour
//! scale, the animation, the frames' colour bar, the cost plot's axis, the figures' file
//! formats). Part of the scenario's schema, owned here by what reads it.

use serde::{Deserialize, Serialize};

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Write a PNG frame every this many iterations; 0 writes none.
    #[serde(default)]
    pub frames_every: u32,
    /// Pixels along the longer side of frames and figures (16 to 8192); the shorter side
    /// follows the domain's aspect.
    #[serde(default = "default_frame_size")]
    pub frame_size: u32,
    /// How the density maps to the heat map's colours.
    #[serde(default)]
    pub colormap_scale: ColormapScale,
    /// An animation of the frames, written when the run ends.
    #[serde(default)]
    pub animation: Animation,
    /// Draw the density's colour bar, with ticks, on the frames too (`density.png` always
    /// has one).
    #[serde(default)]
    pub colorbar: bool,
    /// The y-axis of `cost.png`'s cost panel.
    #[serde(default)]
    pub cost_scale: CostScale,
    /// The file formats of the summary figures, each figure once per format.
    #[serde(default = "default_figures")]
    pub figures: Vec<FigureFormat>,
}

fn default_figures() -> Vec<FigureFormat> {
    vec![FigureFormat::Png]
}

/// Smallest and largest `[output] frame_size`.
pub const FRAME_SIZE_RANGE: std::ops::RangeInclusive<u32> = 16..=8192;

fn default_frame_size() -> u32 {
    800
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            frames_every: 0,
            frame_size: default_frame_size(),
            colormap_scale: ColormapScale::default(),
            animation: Animation::default(),
            colorbar: false,
            cost_scale: CostScale::default(),
            figures: default_figures(),
        }
    }
}

/// `[output] colormap_scale`: how φ maps to a colour.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColormapScale {
    /// Colour position `φ / max φ`.
    #[default]
    Linear,
    /// Colour position linear in `log φ` between the smallest and largest φ in the domain
    /// (for peaked densities).
    Log,
}

/// `[output] animation`: the animation written from the frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Animation {
    /// None.
    #[default]
    None,
    /// `animation.gif`.
    Gif,
    /// `animation.png` (animated PNG).
    Apng,
}

/// `[output] cost_scale`: the y-axis of the cost panel of `cost.png`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CostScale {
    /// Logarithmic when every cost is positive and the largest is more than 10 times the
    /// smallest (H spans more than one decade), linear otherwise.
    #[default]
    Auto,
    /// Linear.
    Linear,
    /// Logarithmic; linear all the same when some cost is zero or negative.
    Log,
}

/// `[output] figures`: a file format of the summary figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FigureFormat {
    /// Raster (`.png`).
    Png,
    /// Vector, text as text (`.svg`).
    Svg,
    /// Vector, one page, the font embedded (`.pdf`).
    Pdf,
}

impl FigureFormat {
    /// Every format, in the order `figures` lists them in a file.
    pub const ALL: [FigureFormat; 3] = [FigureFormat::Png, FigureFormat::Svg, FigureFormat::Pdf];

    /// The file extension, which is also the name in `[output] figures`.
    pub fn extension(self) -> &'static str {
        match self {
            FigureFormat::Png => "png",
            FigureFormat::Svg => "svg",
            FigureFormat::Pdf => "pdf",
        }
    }

    /// The format named `name` (`png`, `svg` or `pdf`).
    pub fn parse(name: &str) -> Option<FigureFormat> {
        Self::ALL.into_iter().find(|f| f.extension() == name)
    }
}

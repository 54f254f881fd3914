//! `animation.gif` or `animation.png` (APNG), assembled from the frame files when a run ends.
//!
//! # How it works
//! The frames are already on disk as PNGs, so the animation reads them back one at a time
//! (never all in memory), in iteration order. The GIF path hands each frame to the `image`
//! crate's encoder, which quantizes it to its own 256-colour palette (NeuQuant) and loops
//! forever. The APNG path writes a `png` crate animated stream with the frame count known up
//! front: each frame is a full RGB image. Both show a frame for [`FRAME_MS`] and hold the
//! last one for [`LAST_FRAME_MS`].

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, RgbaImage};

use super::files::{decode_png, encode_error, partial_path};
use crate::error::{Error, Result};
use crate::render::options::Animation;

/// How long each frame shows, milliseconds.
pub const FRAME_MS: u16 = 100;
/// How long the last frame shows, milliseconds.
pub const LAST_FRAME_MS: u16 = 1500;
/// The `image` crate's GIF quantizer speed (1 best, 30 fastest).
const GIF_SPEED: i32 = 10;

/// The animation file for `kind` in `dir`, if any.
pub fn path(dir: &Path, kind: Animation) -> Option<PathBuf> {
    match kind {
        Animation::None => None,
        Animation::Gif => Some(dir.join("animation.gif")),
        Animation::Apng => Some(dir.join("animation.png")),
    }
}

fn delay(k: usize, count: usize) -> u16 {
    if k + 1 == count {
        LAST_FRAME_MS
    } else {
        FRAME_MS
    }
}

/// Writes the animation of `frames` (PNG files, in order) into `dir`; nothing for
/// `Animation::None` or no frames. Returns the file written.
pub fn write(dir: &Path, kind: Animation, frames: &[PathBuf]) -> Result<Option<PathBuf>> {
    let Some(out) = path(dir, kind) else {
        return Ok(None);
    };
    if frames.is_empty() {
        return Ok(None);
    }
    // Encoded under a temporary name and renamed into place, so `out` is never a
    // half-written animation.
    let tmp = partial_path(&out);
    let encoded = File::create(&tmp)
        .map_err(|source| Error::Write {
            path: out.clone(),
            source,
        })
        .and_then(|file| {
            let writer = BufWriter::new(file);
            match kind {
                Animation::Gif => gif(writer, frames, &out),
                Animation::Apng => apng(writer, frames, &out),
                Animation::None => Ok(()),
            }
        })
        .and_then(|()| {
            std::fs::rename(&tmp, &out).map_err(|source| Error::Write {
                path: out.clone(),
                source,
            })
        });
    if let Err(e) = encoded {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    Ok(Some(out))
}

fn gif(writer: BufWriter<File>, frames: &[PathBuf], out: &Path) -> Result<()> {
    let mut encoder = GifEncoder::new_with_speed(writer, GIF_SPEED);
    encoder
        .set_repeat(Repeat::Infinite)
        .map_err(encode_error(out))?;
    for (k, path) in frames.iter().enumerate() {
        let (w, h, rgb) = decode_png(path)?;
        let rgba: Vec<u8> = rgb
            .chunks_exact(3)
            .flat_map(|c| [c[0], c[1], c[2], 255])
            .collect();
        let image = RgbaImage::from_raw(w, h, rgba).ok_or_else(|| Error::Corrupt {
            path: path.clone(),
            line: None,
            message: "frame data does not match its size".into(),
        })?;
        let delay = Delay::from_numer_denom_ms(u32::from(delay(k, frames.len())), 1);
        encoder
            .encode_frame(image::Frame::from_parts(image, 0, 0, delay))
            .map_err(encode_error(out))?;
    }
    Ok(())
}

fn apng(writer: BufWriter<File>, frames: &[PathBuf], out: &Path) -> Result<()> {
    let (w, h, first) = decode_png(&frames[0])?;
    let mut encoder = png::Encoder::new(writer, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder
        .set_animated(frames.len() as u32, 0)
        .map_err(encode_error(out))?;
    let mut writer = encoder.write_header().map_err(encode_error(out))?;
    for (k, path) in frames.iter().enumerate() {
        let rgb = if k == 0 {
            first.clone()
        } else {
            let (fw, fh, rgb) = decode_png(path)?;
            if (fw, fh) != (w, h) {
                return Err(Error::Corrupt {
                    path: path.clone(),
                    line: None,
                    message: format!("frame is {fw}×{fh}, the first frame {w}×{h}"),
                });
            }
            rgb
        };
        writer
            .set_frame_delay(delay(k, frames.len()), 1000)
            .map_err(encode_error(out))?;
        writer.write_image_data(&rgb).map_err(encode_error(out))?;
    }
    writer.finish().map_err(encode_error(out))
}

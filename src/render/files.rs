//! The PNG files of a run: frame names, encoding and decoding.

use std::io::{BufReader, Cursor};
use std::path::{Path, PathBuf};

use tiny_skia::Pixmap;

use crate::error::{Error, Result};

/// The file of frame `iteration` in `dir`: `dir/frames/frame_NNNNN.png`.
pub fn frame_path(dir: &Path, iteration: u32) -> PathBuf {
    dir.join("frames").join(format!("frame_{iteration:05}.png"))
}

/// An opaque pixmap as a PNG (8-bit RGB; the alpha channel is dropped).
pub fn encode_png(pixmap: &Pixmap) -> Result<Vec<u8>, png::EncodingError> {
    let rgb: Vec<u8> = pixmap
        .data()
        .chunks_exact(4)
        .flat_map(|c| [c[0], c[1], c[2]])
        .collect();
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, pixmap.width(), pixmap.height());
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&rgb)?;
    writer.finish()?;
    Ok(bytes)
}

/// Writes `pixmap` as a PNG file, atomically ([`write_atomic`]).
pub fn write_png(path: &Path, pixmap: &Pixmap) -> Result<()> {
    let bytes = encode_png(pixmap).map_err(encode_error(path))?;
    write_atomic(path, &bytes)
}

/// `dir/.NAME.partial` for `path` = `dir/NAME`: where a file is written before it is
/// renamed into place.
pub fn partial_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "figure".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.partial"))
}

/// Writes `bytes` to `dir/.NAME.partial` and renames it to `path` (`dir/NAME`), so that
/// `path` is either absent, its old content or all of `bytes`; the temporary file is
/// removed on failure.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = partial_path(path);
    let err = |source| Error::Write {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            err(e)
        })
}

/// Reads an 8-bit RGB or RGBA PNG file as `(width, height, RGB bytes)`.
pub fn decode_png(path: &Path) -> Result<(u32, u32, Vec<u8>)> {
    let bytes = std::fs::read(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    decode_png_bytes(&bytes).map_err(|message| Error::Corrupt {
        path: path.to_path_buf(),
        line: None,
        message,
    })
}

/// Decodes an 8-bit RGB or RGBA PNG as `(width, height, RGB bytes)`.
pub fn decode_png_bytes(bytes: &[u8]) -> Result<(u32, u32, Vec<u8>), String> {
    let decoder = png::Decoder::new(BufReader::new(Cursor::new(bytes)));
    let mut reader = decoder
        .read_info()
        .map_err(|e| format!("not a readable PNG: {e}"))?;
    let size = reader.output_buffer_size().ok_or("the PNG is too large")?;
    let mut buf = vec![0; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("not a readable PNG: {e}"))?;
    buf.truncate(info.buffer_size());
    if info.bit_depth != png::BitDepth::Eight {
        return Err(format!(
            "expected 8-bit channels, found {:?}",
            info.bit_depth
        ));
    }
    let rgb = match info.color_type {
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf
            .chunks_exact(4)
            .flat_map(|c| [c[0], c[1], c[2]])
            .collect(),
        other => return Err(format!("expected an RGB or RGBA PNG, found {other:?}")),
    };
    Ok((info.width, info.height, rgb))
}

/// Maps an encoder's error to a write error on `path`.
pub(super) fn encode_error<E: std::error::Error + Send + Sync + 'static>(
    path: &Path,
) -> impl Fn(E) -> Error + '_ {
    move |e| Error::Write {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    }
}

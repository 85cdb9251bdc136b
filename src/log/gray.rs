//! Camera messages to one gray channel on a common 0..=255 scale.
use super::msg::{CompressedImageMsg, GrayFrame, ImageMsg, Message};
use crate::error::{Error, Result};

fn bad(msg: impl Into<String>) -> Error {
    // The caller knows the log path; the message names the field at fault.
    Error::input("camera image", msg)
}

fn luma(r: f32, g: f32, b: f32) -> f32 {
    0.299 * r + 0.587 * g + 0.114 * b
}

fn from_raw(m: &ImageMsg) -> Result<GrayFrame> {
    let (w, h) = (m.width as usize, m.height as usize);
    let bpp = match m.encoding.as_str() {
        "mono8" | "8UC1" => 1,
        "mono16" | "16UC1" => 2,
        "rgb8" | "bgr8" => 3,
        other => {
            return Err(bad(format!(
                "unsupported image encoding '{other}' (supported: mono8, mono16, rgb8, bgr8)"
            )))
        }
    };
    let step = m.step as usize;
    let row = w
        .checked_mul(bpp)
        .ok_or_else(|| bad(format!("image width {w} is too large")))?;
    if step < row {
        return Err(bad(format!(
            "image step {step} is smaller than width {w} x {bpp} bytes"
        )));
    }
    let need = step
        .checked_mul(h)
        .ok_or_else(|| bad("image step x height overflows"))?;
    if need > m.data.len() {
        return Err(bad(format!(
            "image data has {} bytes, step {step} x height {h} needs {need}",
            m.data.len()
        )));
    }
    let mut pixels = Vec::with_capacity(w * h);
    let rows = m.data.chunks_exact(step.max(1)).take(h);
    // 65535 / 257 is exactly 255, so every source saturates at the same value.
    let saturation = 255.0;
    match m.encoding.as_str() {
        "mono8" | "8UC1" => {
            for r in rows {
                pixels.extend(r[..w].iter().map(|&v| v as f32));
            }
        }
        "mono16" | "16UC1" => {
            for r in rows {
                pixels.extend(r[..row].chunks_exact(2).map(|p| {
                    let v = if m.is_bigendian {
                        u16::from_be_bytes([p[0], p[1]])
                    } else {
                        u16::from_le_bytes([p[0], p[1]])
                    };
                    v as f32 / 257.0
                }));
            }
        }
        "bgr8" => {
            for r in rows {
                pixels.extend(
                    r[..row]
                        .chunks_exact(3)
                        .map(|p| luma(p[2] as f32, p[1] as f32, p[0] as f32)),
                );
            }
        }
        _ => {
            for r in rows {
                pixels.extend(
                    r[..row]
                        .chunks_exact(3)
                        .map(|p| luma(p[0] as f32, p[1] as f32, p[2] as f32)),
                );
            }
        }
    }
    // A zero-height or zero-step image has no rows to read.
    if h > 0 && w > 0 && pixels.len() != w * h {
        return Err(bad("image rows could not be read"));
    }
    Ok(GrayFrame {
        stamp_ns: m.header.stamp_ns,
        width: m.width,
        height: m.height,
        pixels,
        saturation,
    })
}

fn from_compressed(m: &CompressedImageMsg) -> Result<GrayFrame> {
    let f = m.format.to_ascii_lowercase();
    let fmt = if f.contains("png") {
        image::ImageFormat::Png
    } else if f.contains("jpeg") || f.contains("jpg") {
        image::ImageFormat::Jpeg
    } else {
        return Err(bad(format!(
            "unsupported compressed image format '{}' (supported: png, jpeg)",
            m.format
        )));
    };
    let img = image::load_from_memory_with_format(&m.data, fmt).map_err(|e| {
        bad(format!(
            "compressed image ({}) cannot be decoded: {e}",
            m.format
        ))
    })?;
    let (width, height) = (img.width(), img.height());
    let sixteen = matches!(
        img.color(),
        image::ColorType::L16
            | image::ColorType::La16
            | image::ColorType::Rgb16
            | image::ColorType::Rgba16
    );
    // The codec hands back RGB in file order; "bgr8; jpeg compressed bgr8" only says what the
    // publisher's raw image was, the compressed file itself is RGB.
    let (pixels, saturation) = if sixteen {
        let px = match img {
            image::DynamicImage::ImageLuma16(g) => {
                g.into_raw().into_iter().map(|v| v as f32 / 257.0).collect()
            }
            other => other
                .to_rgb16()
                .pixels()
                .map(|p| luma(p[0] as f32, p[1] as f32, p[2] as f32) / 257.0)
                .collect(),
        };
        (px, 255.0)
    } else {
        let px = match img {
            image::DynamicImage::ImageLuma8(g) => {
                g.into_raw().into_iter().map(|v| v as f32).collect()
            }
            other => other
                .to_rgb8()
                .pixels()
                .map(|p| luma(p[0] as f32, p[1] as f32, p[2] as f32))
                .collect(),
        };
        (px, 255.0)
    };
    Ok(GrayFrame {
        stamp_ns: m.header.stamp_ns,
        width,
        height,
        pixels,
        saturation,
    })
}

/// Decodes `Image` (mono8, mono16, rgb8, bgr8) or `CompressedImage` (png, jpeg) to gray.
pub fn decode_gray(msg: &Message) -> Result<GrayFrame> {
    match msg {
        Message::Image(m) => from_raw(m),
        Message::CompressedImage(m) => from_compressed(m),
        other => Err(bad(format!(
            "{} is not a camera image",
            other.kind().ros_type()
        ))),
    }
}

//! Images out: an RGBA8 frame, PNG bytes, the contact sheet and the animated
//! GIF preview. The render stages that draw the frames are
//! `sim::stages::render`.

use crate::error::{Result, WispError};

/// An RGBA8 image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height × 4` bytes: red, green, blue, alpha per pixel, rows
    /// top to bottom with no padding.
    pub rgba: Vec<u8>,
}

impl Image {
    /// PNG bytes (8-bit RGBA).
    pub fn png(&self) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgba);
            enc.set_depth(png::BitDepth::Eight);
            let err = |e: png::EncodingError| WispError::InvalidParameter {
                name: "png".into(),
                value: e.to_string(),
                allowed: "an image png can encode".into(),
            };
            let mut w = enc.write_header().map_err(err)?;
            w.write_image_data(&self.rgba).map_err(err)?;
        }
        Ok(out)
    }

    /// An image from PNG bytes (any bit depth and colour type, as 8-bit RGBA).
    pub fn from_png(bytes: &[u8]) -> Result<Image> {
        let err = |e: png::DecodingError| WispError::InvalidParameter {
            name: "png".into(),
            value: e.to_string(),
            allowed: "a PNG image".into(),
        };
        let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
        dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
        let mut reader = dec.read_info().map_err(err)?;
        let size = reader.output_buffer_size().ok_or_else(|| WispError::InvalidParameter {
            name: "png".into(),
            value: "too large".into(),
            allowed: "a PNG image that fits in memory".into(),
        })?;
        let mut buf = vec![0u8; size];
        let info = reader.next_frame(&mut buf).map_err(err)?;
        let (w, h) = (info.width, info.height);
        let px = (w * h) as usize;
        let data = &buf[..info.buffer_size()];
        let rgba = match info.color_type {
            png::ColorType::Rgba => data.to_vec(),
            png::ColorType::Rgb => data.chunks(3).flat_map(|c| [c[0], c[1], c[2], 255]).collect(),
            png::ColorType::GrayscaleAlpha => data.chunks(2).flat_map(|c| [c[0], c[0], c[0], c[1]]).collect(),
            png::ColorType::Grayscale => data.iter().flat_map(|&g| [g, g, g, 255]).collect(),
            png::ColorType::Indexed => unreachable!("EXPAND turns palettes into RGB(A)"),
        };
        debug_assert_eq!(rgba.len(), px * 4);
        Ok(Image {
            width: w,
            height: h,
            rgba,
        })
    }

    /// Box-filtered down by an integer factor.
    pub fn shrink(&self, f: u32) -> Image {
        let f = f.max(1);
        let (w, h) = ((self.width / f).max(1), (self.height / f).max(1));
        let mut rgba = vec![0u8; (w * h * 4) as usize];
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0u32; 4];
                let mut n = 0;
                for sy in y * f..((y + 1) * f).min(self.height) {
                    for sx in x * f..((x + 1) * f).min(self.width) {
                        let i = ((sy * self.width + sx) * 4) as usize;
                        for (a, &v) in acc.iter_mut().zip(&self.rgba[i..i + 4]) {
                            *a += v as u32;
                        }
                        n += 1;
                    }
                }
                let o = ((y * w + x) * 4) as usize;
                for c in 0..4 {
                    rgba[o + c] = (acc[c] / n.max(1)) as u8;
                }
            }
        }
        Image {
            width: w,
            height: h,
            rgba,
        }
    }

    /// Mean absolute difference per channel (RGB), in 0..255 units; infinite
    /// for pictures of different sizes (they are not the same picture).
    pub fn mean_abs_diff(&self, other: &Image) -> f64 {
        if (self.width, self.height) != (other.width, other.height) || self.rgba.len() != other.rgba.len() {
            return f64::INFINITY;
        }
        let mut sum = 0u64;
        let mut n = 0u64;
        for (a, b) in self.rgba.chunks(4).zip(other.rgba.chunks(4)) {
            for c in 0..3 {
                sum += (a[c] as i32 - b[c] as i32).unsigned_abs() as u64;
                n += 1;
            }
        }
        sum as f64 / n.max(1) as f64
    }
}

/// A grid of images, `cols` wide, with a thin gap.
pub fn contact_sheet(images: &[Image], cols: usize) -> Option<Image> {
    let first = images.first()?;
    let (tw, th) = (first.width, first.height);
    let cols = cols.max(1).min(images.len());
    let rows = images.len().div_ceil(cols);
    let gap = 4u32;
    let (w, h) = (cols as u32 * (tw + gap) + gap, rows as u32 * (th + gap) + gap);
    let mut rgba = vec![0u8; (w * h * 4) as usize];
    for px in rgba.chunks_mut(4) {
        px.copy_from_slice(&[24, 24, 28, 255]);
    }
    for (k, im) in images.iter().enumerate() {
        let (cx, cy) = (
            (k % cols) as u32 * (tw + gap) + gap,
            (k / cols) as u32 * (th + gap) + gap,
        );
        for y in 0..th.min(im.height) {
            let src = &im.rgba[(y * im.width * 4) as usize..((y * im.width + tw.min(im.width)) * 4) as usize];
            let o = (((cy + y) * w + cx) * 4) as usize;
            rgba[o..o + src.len()].copy_from_slice(src);
        }
    }
    Some(Image {
        width: w,
        height: h,
        rgba,
    })
}

/// An animated GIF of the frames (`delay` in hundredths of a second), looping.
pub fn gif(frames: &[Image], delay: u16) -> Result<Vec<u8>> {
    let first = frames
        .first()
        .ok_or_else(|| WispError::invalid("--preview", "no frames", "at least one rendered frame"))?;
    let err = |e: gif::EncodingError| WispError::InvalidParameter {
        name: "gif".into(),
        value: e.to_string(),
        allowed: "frames gif can encode".into(),
    };
    let mut out = Vec::new();
    {
        let mut enc = gif::Encoder::new(&mut out, first.width as u16, first.height as u16, &[]).map_err(err)?;
        enc.set_repeat(gif::Repeat::Infinite).map_err(err)?;
        for im in frames {
            let mut rgba = im.rgba.clone();
            let mut f = gif::Frame::from_rgba_speed(im.width as u16, im.height as u16, &mut rgba, 10);
            f.delay = delay;
            enc.write_frame(&f).map_err(err)?;
        }
    }
    Ok(out)
}

//! Decoded RGB images and their PNG encoding.

use std::io::Cursor;

use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};

/// An 8-bit RGB image, row-major, `height × width × 3` bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `height × width × 3` bytes, row by row, R G B per pixel.
    pub pixels: Vec<u8>,
}

impl RgbImage {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![0; width as usize * height as usize * 3],
        }
    }

    /// The RGB value at column `x`, row `y`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]]
    }

    /// Pixels as `f32` in [0, 1], channel-first (`3 × height × width`), the layout a
    /// convolutional network takes.
    pub fn to_chw_f32(&self) -> Vec<f32> {
        let plane = self.width as usize * self.height as usize;
        let mut out = vec![0.0f32; 3 * plane];
        for (i, px) in self.pixels.chunks_exact(3).enumerate() {
            for c in 0..3 {
                out[c * plane + i] = f32::from(px[c]) / 255.0;
            }
        }
        out
    }

    /// Encodes as PNG (deterministic: the same pixels give the same bytes).
    pub fn to_png(&self) -> Result<Vec<u8>, image::ImageError> {
        let mut bytes = Vec::with_capacity(self.pixels.len());
        PngEncoder::new_with_quality(&mut bytes, CompressionType::Fast, FilterType::Paeth)
            .write_image(
                &self.pixels,
                self.width,
                self.height,
                image::ExtendedColorType::Rgb8,
            )?;
        Ok(bytes)
    }

    /// Decodes a PNG (any PNG colour type is converted to 8-bit RGB).
    pub fn from_png(bytes: &[u8]) -> Result<Self, image::ImageError> {
        let img = image::ImageReader::with_format(Cursor::new(bytes), image::ImageFormat::Png)
            .decode()?
            .into_rgb8();
        Ok(Self {
            width: img.width(),
            height: img.height(),
            pixels: img.into_raw(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_is_lossless() {
        let mut img = RgbImage::new(5, 3);
        for (i, p) in img.pixels.iter_mut().enumerate() {
            *p = (i * 17 % 256) as u8;
        }
        let png = img.to_png().unwrap();
        assert_eq!(RgbImage::from_png(&png).unwrap(), img);
        assert_eq!(img.to_png().unwrap(), png);
        let chw = img.to_chw_f32();
        // Pixel (x=1, y=0) green is byte 4 → plane 1, index 1.
        assert_eq!(chw[15 + 1], f32::from(img.pixels[4]) / 255.0);
        assert!(RgbImage::from_png(&png[..png.len() / 2]).is_err());
    }
}

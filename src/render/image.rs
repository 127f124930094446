//! Writing mono8 frames as grayscale PNG files and nearest-neighbour upscaling for viewing.

use std::path::Path;

use super::RenderError;

/// Writes `mono8` (row-major, top row first, `width * height` bytes) as an 8-bit grayscale PNG.
/// The file is written atomically ([`crate::store`]): a reader never sees a half-written image.
pub fn write_png(path: &Path, width: u32, height: u32, mono8: &[u8]) -> Result<(), RenderError> {
    let expected = width as usize * height as usize;
    if mono8.len() != expected || width == 0 || height == 0 {
        return Err(RenderError::ImageSize {
            width,
            height,
            expected,
            got: mono8.len(),
        });
    }
    let io_err = |source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    };
    let png_err = |source| RenderError::Png {
        path: path.to_path_buf(),
        source,
    };
    let mut file = crate::store::AtomicFile::create(path).map_err(io_err)?;
    let mut enc = png::Encoder::new(&mut file, width, height);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(png_err)?;
    writer.write_image_data(mono8).map_err(png_err)?;
    writer.finish().map_err(png_err)?;
    file.commit().map_err(io_err)?;
    Ok(())
}

/// Enlarges a `w` x `h` mono8 image by an integer `factor` (each pixel becomes a
/// `factor` x `factor` block), so a 64x64 frame can be looked at. `factor` 0 is treated as 1.
///
/// # Panics
/// If `mono8.len() != w * h`.
pub fn upscale_nearest(mono8: &[u8], w: u32, h: u32, factor: u32) -> Vec<u8> {
    let (w, h, f) = (w as usize, h as usize, factor.max(1) as usize);
    assert_eq!(mono8.len(), w * h, "upscale_nearest: image is not {w}x{h}");
    let mut out = Vec::with_capacity(w * h * f * f);
    for row in mono8.chunks_exact(w.max(1)).take(h) {
        let start = out.len();
        for &p in row {
            out.extend(std::iter::repeat_n(p, f));
        }
        for _ in 1..f {
            out.extend_from_within(start..start + w * f);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upscale_repeats_pixels_into_blocks() {
        let img = [1u8, 2, 3, 4, 5, 6]; // 3x2
        let up = upscale_nearest(&img, 3, 2, 2);
        assert_eq!(
            up,
            vec![1, 1, 2, 2, 3, 3, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 4, 4, 5, 5, 6, 6]
        );
        assert_eq!(upscale_nearest(&img, 3, 2, 1), img.to_vec());
    }

    #[test]
    fn write_png_rejects_wrong_size() {
        let dir = std::env::temp_dir();
        let err = write_png(&dir.join("never.png"), 4, 4, &[0u8; 15]).unwrap_err();
        assert!(err.to_string().contains("15 bytes"), "{err}");
    }
}

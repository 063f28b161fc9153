//! Pictures taken out of the explorer: a map as a PNG (nearest-neighbour
//! enlarged, so a 64 × 64 map is a sharp 512 × 512 picture on a slide).

use egui::ColorImage;

/// The PNG of `image`, each pixel repeated so the shorter side is at
/// least `min_side` pixels (at most 16 times).
pub fn png_bytes(image: &ColorImage, min_side: usize) -> Result<Vec<u8>, String> {
    let [width, height] = image.size;
    if width == 0 || height == 0 {
        return Err("the map is empty".into());
    }
    let factor = min_side.div_ceil(width.min(height)).clamp(1, 16);
    let (out_w, out_h) = (width * factor, height * factor);
    let mut rgba = Vec::with_capacity(out_w * out_h * 4);
    for row in 0..out_h {
        for col in 0..out_w {
            let pixel = image.pixels[(row / factor) * width + col / factor];
            rgba.extend_from_slice(&pixel.to_srgba_unmultiplied());
        }
    }
    let mut bytes = Vec::new();
    {
        let size = |v: usize| u32::try_from(v).map_err(|_| "the map is too large".to_string());
        let mut encoder = png::Encoder::new(&mut bytes, size(out_w)?, size(out_h)?);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
        writer.write_image_data(&rgba).map_err(|e| e.to_string())?;
        writer.finish().map_err(|e| e.to_string())?;
    }
    Ok(bytes)
}

//! Small line and scatter plots written as PNG files (loss curves, calibration), drawn
//! here so the reports need nothing outside the binary.

use std::io::BufWriter;
use std::path::Path;

/// One series of points.
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub rgb: [u8; 3],
}

const W: usize = 720;
const H: usize = 420;
const MARGIN: usize = 40;

struct Canvas {
    px: Vec<u8>,
}

impl Canvas {
    fn new() -> Canvas {
        Canvas {
            px: vec![255; W * H * 3],
        }
    }
    fn write(&self, path: &Path) -> std::io::Result<()> {
        let file = std::fs::File::create(path)?;
        let mut enc = png::Encoder::new(BufWriter::new(file), W as u32, H as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(std::io::Error::other)?;
        w.write_image_data(&self.px)
            .map_err(std::io::Error::other)?;
        Ok(())
    }
    fn dot(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < W && (y as usize) < H {
            let i = (y as usize * W + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    fn line(&mut self, (x0, y0): (i64, i64), (x1, y1): (i64, i64), c: [u8; 3]) {
        let n = (x1 - x0).abs().max((y1 - y0).abs()).max(1);
        for k in 0..=n {
            let x = x0 + (x1 - x0) * k / n;
            let y = y0 + (y1 - y0) * k / n;
            self.dot(x, y, c);
        }
    }
}

/// Draws `series` on shared axes (y from `y_range`, or fitted) and writes a PNG.
/// Axes are drawn with ticks at the range's ends and middle; the legend is the colour
/// order of `series`, named in the report beside the file.
pub fn write_png(
    path: &Path,
    series: &[Series],
    y_range: Option<(f64, f64)>,
    diagonal: bool,
) -> std::io::Result<()> {
    let all = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if let Some((a, b)) = y_range {
        y0 = a;
        y1 = b;
    }
    if x0 >= x1 {
        x1 = x0 + 1.0;
    }
    if y0 >= y1 {
        y1 = y0 + 1.0;
    }
    let mut c = Canvas::new();
    let sx = |x: f64| MARGIN as i64 + ((x - x0) / (x1 - x0) * (W - 2 * MARGIN) as f64) as i64;
    let sy = |y: f64| (H - MARGIN) as i64 - ((y - y0) / (y1 - y0) * (H - 2 * MARGIN) as f64) as i64;
    let axis = [90, 90, 90];
    c.line((sx(x0), sy(y0)), (sx(x1), sy(y0)), axis);
    c.line((sx(x0), sy(y0)), (sx(x0), sy(y1)), axis);
    for k in 0..=4 {
        let fx = x0 + (x1 - x0) * k as f64 / 4.0;
        let fy = y0 + (y1 - y0) * k as f64 / 4.0;
        c.line((sx(fx), sy(y0)), (sx(fx), sy(y0) + 5), axis);
        c.line((sx(x0) - 5, sy(fy)), (sx(x0), sy(fy)), axis);
        // Light grid.
        c.line((sx(x0), sy(fy)), (sx(x1), sy(fy)), [225, 225, 225]);
    }
    if diagonal {
        c.line((sx(x0), sy(y0)), (sx(x1), sy(y1)), [170, 170, 170]);
    }
    for s in series {
        let pts: Vec<(i64, i64)> = s
            .points
            .iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .map(|&(x, y)| (sx(x), sy(y.clamp(y0, y1))))
            .collect();
        for w in pts.windows(2) {
            c.line(w[0], w[1], s.rgb);
        }
        for &(x, y) in &pts {
            for d in -1..=1 {
                c.dot(x + d, y, s.rgb);
                c.dot(x, y + d, s.rgb);
            }
        }
    }
    c.write(path)
}

/// A grouped bar chart of shares in `[0, 1]`: `groups` groups along x, one bar per
/// series in each (colour, one value per group), gridlines at 0, 50% and 100%. The
/// groups and series are named in the report beside the file.
pub fn write_bars_png(
    path: &Path,
    groups: usize,
    series: &[([u8; 3], Vec<f64>)],
) -> std::io::Result<()> {
    let mut c = Canvas::new();
    let (x0, x1) = (MARGIN as i64, (W - MARGIN) as i64);
    let (ytop, ybot) = (MARGIN as i64, (H - MARGIN) as i64);
    for k in 0..=2 {
        let y = ybot - (ybot - ytop) * k / 2;
        c.line((x0, y), (x1, y), [200, 200, 200]);
    }
    let groups = groups.max(1) as i64;
    let group_w = (x1 - x0) / groups;
    let bars = series.len().max(1) as i64;
    let bar_w = (group_w * 3 / 4 / bars).max(1);
    for g in 0..groups {
        for (b, (rgb, values)) in series.iter().enumerate() {
            let v = values.get(g as usize).copied().unwrap_or(0.0);
            let v = if v.is_finite() {
                v.clamp(0.0, 1.0)
            } else {
                0.0
            };
            let h = ((ybot - ytop) as f64 * v) as i64;
            let left = x0 + g * group_w + group_w / 8 + b as i64 * bar_w;
            for x in left..left + bar_w - 1 {
                c.line((x, ybot), (x, ybot - h), *rgb);
            }
        }
    }
    c.line((x0, ybot), (x1, ybot), [90, 90, 90]);
    c.line((x0, ybot), (x0, ytop), [90, 90, 90]);
    c.write(path)
}

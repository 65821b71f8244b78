//! Minimal line plots as RGB images (loss and PSNR curves for the HTML report): axes, a light
//! grid and one polyline per series, drawn with Wu-free Bresenham lines. Labels are left to the
//! HTML around the image.

use image::{Rgb, RgbImage};

/// One plotted series.
pub struct Series<'a> {
    pub points: &'a [(f64, f64)],
    pub color: [u8; 3],
}

/// Plots `series` into a `width × height` image; `log_y` plots log10 of positive values.
pub fn line_plot(series: &[Series], width: u32, height: u32, log_y: bool) -> RgbImage {
    let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let margin = 8.0;
    let tf = |y: f64| if log_y { y.max(1e-12).log10() } else { y };
    let pts = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        let y = tf(y);
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        return img;
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-12 {
        y1 = y0 + 1.0;
    }
    let (w, h) = (width as f64 - 2.0 * margin, height as f64 - 2.0 * margin);
    let map = |x: f64, y: f64| {
        (
            margin + (x - x0) / (x1 - x0) * w,
            margin + (1.0 - (tf(y) - y0) / (y1 - y0)) * h,
        )
    };
    for k in 0..=4 {
        let gy = margin + h * k as f64 / 4.0;
        line(&mut img, (margin, gy), (margin + w, gy), [225, 225, 225]);
    }
    line(&mut img, (margin, margin), (margin, margin + h), [0, 0, 0]);
    line(
        &mut img,
        (margin, margin + h),
        (margin + w, margin + h),
        [0, 0, 0],
    );
    for s in series {
        for pair in s.points.windows(2) {
            let a = map(pair[0].0, pair[0].1);
            let b = map(pair[1].0, pair[1].1);
            if a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite() {
                line(&mut img, a, b, s.color);
            }
        }
    }
    img
}

fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
    let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let x = (a.0 + (b.0 - a.0) * t).round();
        let y = (a.1 + (b.1 - a.1) * t).round();
        if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    }
}

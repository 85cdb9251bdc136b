//! Debug pictures of a calibration view: the detected corners and their reprojection
//! residuals drawn as arrows, magnified so sub-pixel errors are visible.
use image::{GrayImage, Rgb, RgbImage};

const CORNER: Rgb<u8> = Rgb([0, 220, 0]);
const ARROW: Rgb<u8> = Rgb([255, 40, 40]);
const OUTLIER: Rgb<u8> = Rgb([255, 0, 255]);
const ORIGIN: Rgb<u8> = Rgb([0, 160, 255]);

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: Rgb<u8>) {
    let steps = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).clamp(1, 10_000);
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let x = a[0] + (b[0] - a[0]) * t;
        let y = a[1] + (b[1] - a[1]) * t;
        put(img, x.round() as i64, y.round() as i64, c);
    }
}

fn cross(img: &mut RgbImage, p: [f64; 2], half: f64, c: Rgb<u8>) {
    line(img, [p[0] - half, p[1]], [p[0] + half, p[1]], c);
    line(img, [p[0], p[1] - half], [p[0], p[1] + half], c);
}

/// One view, detected corners as crosses, residuals (predicted − observed) as arrows
/// `arrow_gain` times their length; outliers in magenta, corner (0, 0) marked in blue.
pub fn draw_view(
    gray: &GrayImage,
    corners: &[[f64; 2]],
    residuals: &[[f64; 2]],
    inlier: &[bool],
    arrow_gain: f64,
) -> RgbImage {
    let mut img = RgbImage::from_fn(gray.width(), gray.height(), |x, y| {
        let v = gray.get_pixel(x, y).0[0];
        Rgb([v, v, v])
    });
    for (i, p) in corners.iter().enumerate() {
        let ok = inlier.get(i).copied().unwrap_or(true);
        let colour = match (i, ok) {
            (_, false) => OUTLIER,
            (0, _) => ORIGIN,
            _ => CORNER,
        };
        cross(&mut img, *p, 3.0, colour);
        if let Some(r) = residuals.get(i) {
            let tip = [p[0] + r[0] * arrow_gain, p[1] + r[1] * arrow_gain];
            line(&mut img, *p, tip, if ok { ARROW } else { OUTLIER });
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrows_point_along_the_residual() {
        let gray = GrayImage::new(40, 40);
        let img = draw_view(&gray, &[[10.0, 10.0]], &[[0.5, 0.0]], &[true], 20.0);
        // The arrow of a 0.5 px residual at gain 20 reaches 10 px to the right, not to the left.
        assert_eq!(img.get_pixel(20, 10), &ARROW);
        assert_eq!(img.get_pixel(1, 10), &Rgb([0, 0, 0]));
        assert_eq!(img.get_pixel(10, 13), &ORIGIN);
    }
}

//! Error metrics of an image against a reference (brute force), for tests, `compare` and
//! benchmarks.

use serde::Serialize;

use crate::color::luminance;
use crate::film::Image;

/// Error metrics of an image against a reference of the same size.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImageError {
    /// Root mean squared error over pixels and channels.
    pub rmse: f64,
    /// Σ (a − b)² / Σ b² over pixels and channels.
    pub relative_mse: f64,
    /// Mean over pixels of the relative luminance error (see [`relative_error`]).
    pub mean_relative_error: f64,
    /// Share of pixels whose relative luminance error is at most `tolerance`.
    pub within_tolerance: f64,
    /// The tolerance of `within_tolerance`.
    pub tolerance: f64,
    /// The largest relative luminance error of one pixel (the worst pixel).
    pub worst_relative_error: f64,
    /// Share of pixels whose relative luminance error exceeds [`FAR_OFF`].
    pub far_off: f64,
}

/// A pixel is "far off" by more than this relative luminance error (the stability issue's 25 %).
pub const FAR_OFF: f64 = 0.25;

/// `|a − b| / max(b, floor)` on luminance, with `floor` 1e-3 of the reference's mean luminance,
/// so that black reference pixels count as right only when the image is black there too.
pub fn relative_error(a: glam::Vec3, b: glam::Vec3, floor: f64) -> f64 {
    let (la, lb) = (luminance(a) as f64, luminance(b) as f64);
    (la - lb).abs() / lb.max(floor)
}

/// Per pixel, [`relative_error`] of `image` against `reference`.
pub fn relative_errors(image: &Image, reference: &Image) -> Vec<f64> {
    let n = reference.pixels.len().max(1) as f64;
    let mean_ref = reference
        .pixels
        .iter()
        .map(|&p| luminance(p) as f64)
        .sum::<f64>()
        / n;
    let floor = (1e-3 * mean_ref).max(1e-12);
    image
        .pixels
        .iter()
        .zip(&reference.pixels)
        .map(|(&a, &b)| relative_error(a, b, floor))
        .collect()
}

impl ImageError {
    /// Compare `image` with `reference`; `tolerance` is the relative error a pixel may have to
    /// count in `within_tolerance`.
    pub fn between(image: &Image, reference: &Image, tolerance: f64) -> Self {
        assert_eq!(
            image.pixels.len(),
            reference.pixels.len(),
            "images of one size"
        );
        let n = image.pixels.len().max(1) as f64;
        let (mut se, mut ref2) = (0.0f64, 0.0f64);
        for (a, b) in image.pixels.iter().zip(&reference.pixels) {
            se += (*a - *b).as_dvec3().length_squared();
            ref2 += b.as_dvec3().length_squared();
        }
        let errors = relative_errors(image, reference);
        Self {
            rmse: (se / (3.0 * n)).sqrt(),
            relative_mse: if ref2 > 0.0 { se / ref2 } else { se },
            mean_relative_error: errors.iter().sum::<f64>() / n,
            within_tolerance: errors.iter().filter(|&&e| e <= tolerance).count() as f64 / n,
            tolerance,
            worst_relative_error: errors.iter().copied().fold(0.0, f64::max),
            far_off: errors.iter().filter(|&&e| e > FAR_OFF).count() as f64 / n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn metrics_of_a_known_difference() {
        let mut reference = Image::new(2, 2);
        reference.pixels = vec![Vec3::ONE, Vec3::ONE, Vec3::splat(2.0), Vec3::ZERO];
        let mut image = reference.clone();
        image.pixels[0] = Vec3::splat(1.1); // 10 % off
        image.pixels[3] = Vec3::splat(0.5); // black in the reference
        let e = ImageError::between(&image, &reference, 0.05);
        assert!((e.within_tolerance - 0.5).abs() < 1e-12);
        let se = 3.0 * 0.01 + 3.0 * 0.25;
        assert!((e.relative_mse - se / (3.0 + 3.0 + 12.0)).abs() < 1e-6);
        assert!((e.rmse - (se / 12.0f64).sqrt()).abs() < 1e-6);
        // The worst pixel is the one black in the reference: 0.5 over the floor, 1e-3 of the
        // mean luminance 1; it alone is more than 25 % off.
        assert!((e.worst_relative_error - 500.0).abs() < 0.5, "{e:?}");
        assert!((e.far_off - 0.25).abs() < 1e-12);
        assert_eq!(
            ImageError::between(&reference, &reference, 0.0).within_tolerance,
            1.0
        );
    }
}

//! The pinhole camera: pixel and sub-pixel position → primary ray.
//!
//! Right-handed: `right = forward × up`, so a camera looking down +z with +y up has +x on its
//! left, as in the Cornell box's published data.

use glam::Vec3;

use crate::accel::Ray;
use crate::scene::CameraSettings;

/// A pinhole camera with its orthonormal frame.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    /// Eye position.
    pub position: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    tan_half_fov: f32,
    aspect: f32,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
}

impl Camera {
    /// The camera of the scene's settings (already validated by the scene).
    pub fn new(s: &CameraSettings) -> Self {
        let forward = (s.target - s.position).normalize();
        let right = forward.cross(s.up).normalize();
        let up = right.cross(forward);
        Self {
            position: s.position,
            forward,
            right,
            up,
            tan_half_fov: (0.5 * s.fov_y_deg.to_radians()).tan(),
            aspect: s.width as f32 / s.height as f32,
            width: s.width,
            height: s.height,
        }
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The primary ray through pixel `(x, y)` (row 0 at the top) at sub-pixel offset
    /// `(sx, sy)` ∈ [0, 1)².
    pub fn ray(&self, x: u32, y: u32, sx: f32, sy: f32) -> Ray {
        let px =
            (2.0 * (x as f32 + sx) / self.width as f32 - 1.0) * self.aspect * self.tan_half_fov;
        let py = (1.0 - 2.0 * (y as f32 + sy) / self.height as f32) * self.tan_half_fov;
        let dir = (self.forward + px * self.right + py * self.up).normalize();
        Ray::new(self.position, dir, 0.0, f32::INFINITY)
    }

    /// Where `p` falls on the image, in pixels: the inverse of [`Camera::ray`], so pixel
    /// `(x, y)` covers `[x, x + 1) × [y, y + 1)`. `None` for a point not in front of the eye
    /// (on or behind the plane through it facing the view direction), which no camera ray
    /// reaches.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32)> {
        let d = p - self.position;
        let z = d.dot(self.forward);
        if z.is_nan() || z <= 0.0 {
            return None;
        }
        let (px, py) = (d.dot(self.right) / z, d.dot(self.up) / z);
        Some((
            (px / (self.aspect * self.tan_half_fov) + 1.0) * 0.5 * self.width as f32,
            (1.0 - py / self.tan_half_fov) * 0.5 * self.height as f32,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_ray_looks_at_target_and_corners_span_fov() {
        let s = CameraSettings {
            position: Vec3::new(0.0, 0.0, -5.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_y_deg: 90.0,
            width: 200,
            height: 100,
            emission_spp: 1,
        };
        let c = Camera::new(&s);
        let r = c.ray(100, 50, 0.0, 0.0);
        assert!((r.dir - Vec3::Z).length() < 1e-6);
        // Top edge of the image: 45° up.
        let top = c.ray(100, 0, 0.0, 0.0);
        assert!((top.dir.angle_between(Vec3::Z) - std::f32::consts::FRAC_PI_4).abs() < 1e-5);
        assert!(top.dir.y > 0.0);
        // Left edge: x > 0 for a camera looking down +z (right-handed).
        let left = c.ray(0, 50, 0.0, 0.0);
        assert!(left.dir.x > 0.0);
        assert!(
            (left.dir.x / left.dir.z - 2.0).abs() < 1e-5,
            "aspect 2 at 90° vertical fov"
        );
    }

    #[test]
    fn project_inverts_ray() {
        let s = CameraSettings {
            position: Vec3::new(1.0, 2.0, -5.0),
            target: Vec3::new(0.5, 0.0, 3.0),
            up: Vec3::new(0.1, 1.0, 0.0),
            fov_y_deg: 50.0,
            width: 64,
            height: 48,
            emission_spp: 1,
        };
        let c = Camera::new(&s);
        for (x, y, sx, sy) in [(0, 0, 0.1, 0.2), (63, 47, 0.9, 0.99), (20, 30, 0.5, 0.5)] {
            let r = c.ray(x, y, sx, sy);
            let (fx, fy) = c.project(r.origin + 7.0 * r.dir).expect("in front");
            assert!((fx - (x as f32 + sx)).abs() < 1e-3, "{fx} for {x} + {sx}");
            assert!((fy - (y as f32 + sy)).abs() < 1e-3, "{fy} for {y} + {sy}");
        }
        let behind = c.position - (s.target - s.position);
        assert_eq!(c.project(behind), None);
        assert_eq!(c.project(c.position), None);
    }
}

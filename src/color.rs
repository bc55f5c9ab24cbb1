//! Colour: the one scalar the methods reduce RGB to.

use glam::Vec3;

/// Luminance (Rec. 709 weights), the scalar the matrix methods work in.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

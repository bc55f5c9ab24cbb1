//! # manylights
//!
//! Rendering with many virtual point lights (VPLs). The pipeline, in the order of the modules:
//!
//! 1. [`scene`]: a TOML scene file with OBJ/MTL or PLY meshes → an immutable [`scene::Scene`].
//! 2. [`accel`]: the scene's triangles → a [`accel::Tracer`] (Embree or the obvhs BVH).
//! 3. [`camera`], [`gather`]: primary rays → gather points, the rows of the lighting matrix.
//! 4. [`vpl`]: light tracing → VPLs, its columns.
//! 5. [`light_tree`]: the VPLs clustered in a binary tree with bounds, for the cut methods.
//! 6. [`shading`]: the one unshadowed-contribution function `U_ij` and the one shadow ray,
//!    between points placed by [`offset`], the one ray-offset policy.
//! 7. [`methods`]: which entries of the matrix get a shadow ray, and how the rest are estimated.
//! 8. [`film`], [`output`], [`stats`]: pixels, EXR/PNG files and the stats JSON;
//!    [`report`]: error metrics against a reference.
//!
//! [`render::run`] strings these together, tile by tile of a fixed grid ([`tiles`], so that a
//! share of the tiles rendered elsewhere merges into the same frame), after [`memory`] has estimated what the render
//! needs; [`verify`] cross-checks the back ends on a render's rays and [`bench`] times them;
//! [`evaluate`] runs suites of scenes × methods × quality ladders against cached references
//! and reports speed against accuracy.
//! Around them: [`error`], [`choice`] (enums chosen by name), [`rng`] (seeded streams),
//! [`config`] (settings), [`progress`],
//! [`color`] (luminance) and [`warp`] (random directions).
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod choice;
pub mod error;
pub mod rng;
pub mod config;
pub mod progress;
pub mod scene;
pub mod accel;
pub mod color;
pub mod warp;
pub mod offset;
pub mod camera;
pub mod gather;
pub mod vpl;
pub mod light_tree;
pub mod shading;
pub mod methods;
pub mod film;
pub mod output;
pub mod stats;
pub mod report;
pub mod memory;
pub mod tiles;
pub mod render;
pub mod verify;
pub mod bench;
pub mod evaluate;
#[cfg(test)]
mod test_dir;

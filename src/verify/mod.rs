//! Render-level checks and measurements that use the whole pipeline: the Embree/obvhs
//! cross-check of identical visibility ([`crosscheck`]) and the ray sets the tracer benchmark
//! times ([`ray_sets`]).

pub mod crosscheck;
pub mod ray_sets;

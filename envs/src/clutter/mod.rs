//! Object search in tabletop clutter: a dual-arm robot looks for a target
//! hidden among objects on a table, simulated with rapier3d.

pub mod belief;
pub mod cache;
pub mod calibration;
pub mod camera;
pub mod env;
pub mod grasp;
pub mod icp;
pub mod objects;
pub mod perception;
pub mod robot;
pub mod scene;
#[cfg(test)]
mod tests;
pub mod vision;
pub use env::{Clutter, ClutterAction, ClutterConfig, ClutterState, ClutterTruth};
pub mod actions;
pub mod lookahead;

//! Tracking: the skin bands in every frame, the body in 3D, its motion and contacts.

pub mod body;
pub mod colour;
pub mod motion;

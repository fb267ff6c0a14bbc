//! Floor calibration from the blocks (a later issue builds the detection and fit).
//! For now: the ArUco dictionaries, shared by the renderer and the detector.

pub mod aruco;

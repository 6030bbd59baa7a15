//! Observation frames (in progress)

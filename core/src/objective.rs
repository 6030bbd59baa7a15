//! objective (in progress)

//! Gaussian-process belief (in progress).

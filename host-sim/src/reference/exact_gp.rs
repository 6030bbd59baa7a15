//! Exact dense GP (in progress).

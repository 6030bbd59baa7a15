//! drone (in progress)

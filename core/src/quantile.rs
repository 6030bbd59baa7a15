//! quantile (in progress)

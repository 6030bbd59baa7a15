//! ipp (in progress)

//! POMCPOW (in progress)

//! The stage sequence of `reconstruct`.

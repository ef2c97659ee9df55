//! Geometry of single centrelines and of fields over a tangle (supplement "Chirality").
pub mod curve;
pub mod grid;
pub mod spacing;

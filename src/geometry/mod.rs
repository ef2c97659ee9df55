//! Geometry of single centrelines and of fields over a tangle (supplement "Chirality").
pub mod correlation;
pub mod curve;
pub mod fields;
pub mod grid;
pub mod spacing;
pub mod spline;

//! Active Kirchhoff filaments (supplement "Elastic model", "Tangling and untangling simulations").
pub mod elastic;
pub mod params;
pub mod rod;
pub mod contact;
pub mod activity;
pub mod damping;
pub mod integrator;

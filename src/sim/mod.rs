//! Active Kirchhoff filaments (supplement "Elastic model", "Tangling and untangling simulations").
pub mod activity;
pub mod contact;
pub mod damping;
pub mod elastic;
pub mod integrator;
pub mod params;
pub mod render;
pub mod rod;
pub mod run;
pub mod scene;

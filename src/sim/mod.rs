//! Active Kirchhoff filaments (supplement "Elastic model", "Tangling and untangling simulations").

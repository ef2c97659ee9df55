//! Worm-head tracks to gait parameters (supplement "Estimation of model parameters").

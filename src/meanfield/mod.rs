//! The mean-field tangling model (main text eq. 3, supplement "Mean-field tangling model").

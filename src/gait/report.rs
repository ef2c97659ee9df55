//! gait.json, gait.csv and figures (filled in below).

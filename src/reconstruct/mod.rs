//! Segmented volumes to centrelines (supplement "Worm Ultrasound methods").

//! The option structs refuse bad settings themselves, so a Rust or Python caller gets
//! the same checks (and messages) as the CLI; each message names the flag and the field.

use tanglekit::gait::synth::SynthParams;
use tanglekit::gait::tracks::ReadOptions;
use tanglekit::reconstruct::CentrelineOptions;

fn synth() -> SynthParams {
    SynthParams {
        alpha: 3.0,
        lambda: 0.5,
        speed: 0.2,
        rot_noise: 0.0,
        trans_noise: 0.0,
        pos_noise: 0.0,
        fps: 10.0,
        duration: 60.0,
    }
}

#[test]
fn synth_params_validate() {
    assert!(synth().validate().is_ok());
    // Noise may be zero, frame rate may not.
    let e = SynthParams {
        fps: 0.0,
        ..synth()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert_eq!(e, "--fps (fps) 0: must be positive");
    let e = SynthParams {
        rot_noise: -1.0,
        ..synth()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert_eq!(e, "--rot-noise (rot_noise) -1: must be zero or positive");
    let e = SynthParams {
        alpha: f64::NAN,
        ..synth()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("--alpha (alpha) NaN"), "{e}");
}

#[test]
fn centreline_options_validate() {
    assert!(CentrelineOptions::default().validate().is_ok());
    let e = CentrelineOptions {
        core_fraction: 1.0,
        ..Default::default()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert_eq!(e, "--core-fraction (core_fraction) 1 must lie in [0, 1)");
    let e = CentrelineOptions {
        k: 1,
        ..Default::default()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert_eq!(e, "--k (k) 1 must be at least 2");
    let e = CentrelineOptions {
        spacing: 0.0,
        ..Default::default()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert_eq!(e, "--spacing (spacing) 0 must be a positive number");
}

#[test]
fn read_options_validate() {
    assert!(ReadOptions::default().validate().is_ok());
    let e = ReadOptions {
        pixel_size: Some(-0.5),
        frame_interval: None,
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert_eq!(e, "--pixel-size (pixel_size) -0.5: must be positive");
    let e = ReadOptions {
        pixel_size: None,
        frame_interval: Some(f64::INFINITY),
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert_eq!(e, "--frame-interval (frame_interval) inf: must be positive");
}

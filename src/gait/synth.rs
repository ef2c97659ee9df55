//! Synthetic worm-head tracks from the supplement's 2D head model (eq. SDE2):
//!
//! dX = v N_theta dt + sqrt(2 D_T) dB,   d theta = (-1)^S(t) alpha dt + sqrt(2 D_R) dW,
//!
//! with S a rate-lambda Poisson process started from a fair coin, plus Gaussian
//! localisation (position) noise of standard deviation `pos_noise` on every recorded
//! position, which is what a tracker adds on top of the model.
//!
//! Switching times are drawn exactly (exponential waiting times); between switches the
//! heading drift is integrated exactly, the position by the trapezoidal rule on
//! `SUBSTEPS` sub-steps per frame (heading change per sub-step ~ 0.05 rad in the paper's
//! regimes, position error ~1e-4 of a step). Each track draws from its own random
//! stream (`util::rng_for(seed, track)`), so a track does not depend on how many
//! others are drawn or on the thread count.

use crate::util::rng_for;
use rand::Rng;
use rand_distr::{Distribution, Exp, StandardNormal};
use rayon::prelude::*;

/// Parameters of the head model, in mm and s.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct SynthParams {
    /// Turning rate alpha, rad/s.
    pub alpha: f64,
    /// Switching rate lambda, 1/s.
    pub lambda: f64,
    /// Speed v, mm/s.
    pub speed: f64,
    /// Rotational diffusivity D_R, rad^2/s.
    pub rot_noise: f64,
    /// Translational diffusivity D_T, mm^2/s.
    pub trans_noise: f64,
    /// Localisation noise, standard deviation per coordinate, mm.
    pub pos_noise: f64,
    /// Frames per second.
    pub fps: f64,
    /// Track duration, s.
    pub duration: f64,
}

impl SynthParams {
    /// Refuse parameters the head model is not defined for, before any track is drawn;
    /// each message names the option as the CLI flag and as the field, so both a command
    /// line and a Python or Rust caller can find it.
    pub fn validate(&self) -> crate::error::Result<()> {
        for (flag, field, v, strict) in [
            ("--alpha", "alpha", self.alpha, false),
            ("--lambda", "lambda", self.lambda, false),
            ("--speed", "speed", self.speed, false),
            ("--rot-noise", "rot_noise", self.rot_noise, false),
            ("--pos-noise", "pos_noise", self.pos_noise, false),
            ("--trans-noise", "trans_noise", self.trans_noise, false),
            ("--fps", "fps", self.fps, true),
            ("--duration", "duration", self.duration, true),
        ] {
            if !(v.is_finite() && (v > 0.0 || (!strict && v == 0.0))) {
                return Err(crate::error::Error::Invalid(format!(
                    "{flag} ({field}) {v}: must be {}",
                    if strict {
                        "positive"
                    } else {
                        "zero or positive"
                    }
                )));
            }
        }
        Ok(())
    }
}

/// Sub-steps per frame for the position quadrature.
pub const SUBSTEPS: usize = 8;

/// One synthetic track: recorded positions (with localisation noise), the true
/// heading and turning sign at each frame.
#[derive(Debug, Clone)]
pub struct SynthTrack {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub theta: Vec<f64>,
    pub sign: Vec<i8>,
    /// Number of direction switches that happened.
    pub n_switches: usize,
}

/// Simulate one track from stream `index` of `seed`.
pub fn simulate_track(p: &SynthParams, seed: u64, index: u64) -> SynthTrack {
    let mut rng = rng_for(seed, index);
    let dt = 1.0 / p.fps;
    let n = (p.duration * p.fps).round().max(1.0) as usize + 1;
    let h = dt / SUBSTEPS as f64;
    let exp = (p.lambda > 0.0).then(|| Exp::new(p.lambda).expect("lambda > 0"));
    let draw_wait = |rng: &mut rand_chacha::ChaCha8Rng| match &exp {
        Some(e) => e.sample(rng),
        None => f64::INFINITY,
    };
    let mut theta: f64 = rng.gen::<f64>() * std::f64::consts::TAU;
    let mut s: f64 = if rng.gen::<bool>() { 1.0 } else { -1.0 };
    let mut next_switch = draw_wait(&mut rng);
    let (mut x, mut y) = (0.0f64, 0.0f64);
    let mut t = 0.0f64;
    let rot_sd = (2.0 * p.rot_noise * h).sqrt();
    let tr_sd = (2.0 * p.trans_noise * h).sqrt();
    let mut out = SynthTrack {
        x: Vec::with_capacity(n),
        y: Vec::with_capacity(n),
        theta: Vec::with_capacity(n),
        sign: Vec::with_capacity(n),
        n_switches: 0,
    };
    let mut record = |x: f64, y: f64, theta: f64, s: f64, rng: &mut rand_chacha::ChaCha8Rng| {
        let ex: f64 = rng.sample(StandardNormal);
        let ey: f64 = rng.sample(StandardNormal);
        out.x.push(x + p.pos_noise * ex);
        out.y.push(y + p.pos_noise * ey);
        out.theta.push(theta);
        out.sign.push(if s > 0.0 { 1 } else { -1 });
    };
    record(x, y, theta, s, &mut rng);
    for _ in 1..n {
        for _ in 0..SUBSTEPS {
            let t_end = t + h;
            // Exact drift over the sub-step, switching at the drawn times.
            let mut drift = 0.0;
            let mut tc = t;
            while next_switch < t_end {
                drift += s * (next_switch - tc);
                tc = next_switch;
                s = -s;
                out.n_switches += 1;
                next_switch += draw_wait(&mut rng);
            }
            drift += s * (t_end - tc);
            let z: f64 = rng.sample(StandardNormal);
            let theta_new = theta + p.alpha * drift + rot_sd * z;
            let (s0, c0) = theta.sin_cos();
            let (s1, c1) = theta_new.sin_cos();
            let bx: f64 = rng.sample(StandardNormal);
            let by: f64 = rng.sample(StandardNormal);
            x += 0.5 * p.speed * h * (c0 + c1) + tr_sd * bx;
            y += 0.5 * p.speed * h * (s0 + s1) + tr_sd * by;
            theta = theta_new;
            t = t_end;
        }
        record(x, y, theta, s, &mut rng);
    }
    out
}

/// `tr` with the head standing still from frame `from` to frame `to` (recorded with
/// localisation noise `pos_noise` about the position at `from`) and crawling on from
/// there as it did from `to`: a track off the model (whose head always crawls), for
/// tests of how a fit treats a stall. Heading and sign are those of the original.
pub fn with_stall(
    tr: &SynthTrack,
    from: usize,
    to: usize,
    pos_noise: f64,
    seed: u64,
) -> SynthTrack {
    let n = tr.x.len();
    let (a, b) = (from.min(n - 1), to.min(n - 1).max(from.min(n - 1)));
    let mut rng = rng_for(seed, 1 << 40);
    let (dx, dy) = (tr.x[b] - tr.x[a], tr.y[b] - tr.y[a]);
    let mut out = tr.clone();
    for f in a..n {
        if f < b {
            let ex: f64 = rng.sample(StandardNormal);
            let ey: f64 = rng.sample(StandardNormal);
            out.x[f] = tr.x[a] + pos_noise * ex;
            out.y[f] = tr.y[a] + pos_noise * ey;
        } else {
            out.x[f] = tr.x[f] - dx;
            out.y[f] = tr.y[f] - dy;
        }
    }
    out
}

/// Simulate `count` tracks in parallel (deterministic: track k uses stream k).
pub fn simulate_tracks(p: &SynthParams, count: usize, seed: u64) -> Vec<SynthTrack> {
    (0..count as u64)
        .into_par_iter()
        .map(|k| simulate_track(p, seed, k))
        .collect()
}

/// Write tracks as a TrackMate 7 spot table (four header rows, mm and s).
pub fn write_trackmate_csv(
    w: &mut dyn std::io::Write,
    tracks: &[SynthTrack],
    fps: f64,
) -> std::io::Result<()> {
    writeln!(
        w,
        "LABEL,ID,TRACK_ID,QUALITY,POSITION_X,POSITION_Y,POSITION_Z,POSITION_T,FRAME"
    )?;
    writeln!(w, "Label,Spot ID,Track ID,Quality,X,Y,Z,T,Frame")?;
    writeln!(w, "Label,Spot ID,Track ID,Quality,X,Y,Z,T,Frame")?;
    writeln!(w, ",,,(quality),(mm),(mm),(mm),(sec),")?;
    let mut id = 0usize;
    for (k, tr) in tracks.iter().enumerate() {
        for f in 0..tr.x.len() {
            writeln!(
                w,
                "ID{id},{id},{k},1.0,{:.9},{:.9},0.0,{:.9},{f}",
                tr.x[f],
                tr.y[f],
                f as f64 / fps
            )?;
            id += 1;
        }
    }
    Ok(())
}

/// Write tracks as a TrackMate session file (the layout of TrackMate 7's File > Save:
/// `Model` with `AllSpots` grouped by frame, `AllTracks` as edge lists and
/// `FilteredTracks`, then `Settings`), mm and s. Spot, edge and track features carry
/// the attributes TrackMate writes, so a reader is measured on files of realistic
/// size (about 600 bytes a spot); values not known here (intensities, costs) are
/// plausible constants. Spot IDs count frame by frame, as detection creates them.
pub fn write_trackmate_session_xml(
    w: &mut dyn std::io::Write,
    tracks: &[SynthTrack],
    fps: f64,
) -> std::io::Result<()> {
    let dt = 1.0 / fps;
    let n_frames = tracks.iter().map(|t| t.x.len()).max().unwrap_or(0);
    let n_spots: usize = tracks.iter().map(|t| t.x.len()).sum();
    let k = tracks.len();
    let id = |f: usize, tr: usize| f * k + tr;
    writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#)?;
    writeln!(w, r#"<TrackMate version="7.11.1">"#)?;
    writeln!(
        w,
        "  <Log>TrackMate v7.11.1 started on:\nSynthetic session written by tanglekit synth-tracks.\n</Log>"
    )?;
    writeln!(w, r#"  <Model spatialunits="mm" timeunits="sec">"#)?;
    writeln!(w, "    <FeatureDeclarations>\n      <SpotFeatures>")?;
    for (f, name, dim, isint) in [
        ("QUALITY", "Quality", "QUALITY", false),
        ("POSITION_X", "X", "POSITION", false),
        ("POSITION_Y", "Y", "POSITION", false),
        ("POSITION_Z", "Z", "POSITION", false),
        ("POSITION_T", "T", "TIME", false),
        ("FRAME", "Frame", "NONE", true),
        ("RADIUS", "Radius", "LENGTH", false),
        ("VISIBILITY", "Visibility", "NONE", true),
    ] {
        writeln!(
            w,
            r#"        <Feature feature="{f}" name="{name}" shortname="{name}" dimension="{dim}" isint="{isint}" />"#
        )?;
    }
    writeln!(w, "      </SpotFeatures>\n    </FeatureDeclarations>")?;
    writeln!(w, r#"    <AllSpots nspots="{n_spots}">"#)?;
    for f in 0..n_frames {
        writeln!(w, r#"      <SpotsInFrame frame="{f}">"#)?;
        for (j, tr) in tracks.iter().enumerate() {
            if f >= tr.x.len() {
                continue;
            }
            let i = id(f, j);
            writeln!(
                w,
                r#"        <Spot ID="{i}" name="ID{i}" STD_INTENSITY_CH1="21.437" QUALITY="38.215" POSITION_T="{:.9}" MAX_INTENSITY_CH1="212.0" TOTAL_INTENSITY_CH1="31857.0" CONTRAST_CH1="0.412" FRAME="{f}" MEDIAN_INTENSITY_CH1="141.0" VISIBILITY="1" RADIUS="0.05" MIN_INTENSITY_CH1="74.0" SNR_CH1="2.874" ELLIPSE_MAJOR="0.061" ELLIPSE_MINOR="0.043" ELLIPSE_THETA="1.208" ELLIPSE_ASPECTRATIO="1.419" AREA="0.0078" PERIMETER="0.314" CIRCULARITY="0.993" SOLIDITY="1.0" SHAPE_INDEX="3.557" POSITION_X="{:.9}" POSITION_Y="{:.9}" POSITION_Z="0.0" MEAN_INTENSITY_CH1="139.72" />"#,
                f as f64 * dt,
                tr.x[f],
                tr.y[f]
            )?;
        }
        writeln!(w, "      </SpotsInFrame>")?;
    }
    writeln!(w, "    </AllSpots>\n    <AllTracks>")?;
    for (j, tr) in tracks.iter().enumerate() {
        let n = tr.x.len();
        let dur = n.saturating_sub(1) as f64 * dt;
        writeln!(
            w,
            r#"      <Track name="Track_{j}" TRACK_ID="{j}" TRACK_INDEX="{j}" NUMBER_SPOTS="{n}" NUMBER_GAPS="0" NUMBER_SPLITS="0" NUMBER_MERGES="0" NUMBER_COMPLEX="0" LONGEST_GAP="0" TRACK_DURATION="{dur:.6}" TRACK_START="0.0" TRACK_STOP="{dur:.6}" TRACK_DISPLACEMENT="{:.6}" TRACK_X_LOCATION="{:.6}" TRACK_Y_LOCATION="{:.6}" TRACK_Z_LOCATION="0.0" TRACK_MEAN_SPEED="1.0" TRACK_MAX_SPEED="1.0" TRACK_MIN_SPEED="1.0" TRACK_MEDIAN_SPEED="1.0" TRACK_STD_SPEED="0.0" TRACK_MEAN_QUALITY="38.215" TOTAL_DISTANCE_TRAVELED="1.0" MAX_DISTANCE_TRAVELED="1.0" CONFINEMENT_RATIO="0.5" MEAN_STRAIGHT_LINE_SPEED="0.5" LINEARITY_OF_FORWARD_PROGRESSION="0.5" MEAN_DIRECTIONAL_CHANGE_RATE="0.1">"#,
            (tr.x[n - 1] - tr.x[0]).hypot(tr.y[n - 1] - tr.y[0]),
            tr.x.iter().sum::<f64>() / n as f64,
            tr.y.iter().sum::<f64>() / n as f64,
        )?;
        for f in 1..n {
            let step = (tr.x[f] - tr.x[f - 1]).hypot(tr.y[f] - tr.y[f - 1]);
            writeln!(
                w,
                r#"        <Edge SPOT_SOURCE_ID="{}" SPOT_TARGET_ID="{}" LINK_COST="{:.6}" DIRECTIONAL_CHANGE_RATE="0.0" SPEED="{:.6}" DISPLACEMENT="{step:.6}" EDGE_TIME="{:.6}" EDGE_X_LOCATION="{:.6}" EDGE_Y_LOCATION="{:.6}" EDGE_Z_LOCATION="0.0" />"#,
                id(f - 1, j),
                id(f, j),
                step * step,
                step / dt,
                (f as f64 - 0.5) * dt,
                0.5 * (tr.x[f] + tr.x[f - 1]),
                0.5 * (tr.y[f] + tr.y[f - 1]),
            )?;
        }
        writeln!(w, "      </Track>")?;
    }
    writeln!(w, "    </AllTracks>\n    <FilteredTracks>")?;
    for j in 0..k {
        writeln!(w, r#"      <TrackID TRACK_ID="{j}" />"#)?;
    }
    writeln!(w, "    </FilteredTracks>\n  </Model>\n  <Settings>")?;
    writeln!(
        w,
        r#"    <ImageData filename="synthetic.tif" folder="" width="1024" height="1024" nslices="1" nframes="{n_frames}" pixelwidth="1.0" pixelheight="1.0" voxeldepth="1.0" timeinterval="{dt}" />"#
    )?;
    writeln!(
        w,
        r#"    <BasicSettings xstart="0" xend="1023" ystart="0" yend="1023" zstart="0" zend="0" tstart="0" tend="{}" />"#,
        n_frames.saturating_sub(1)
    )?;
    writeln!(
        w,
        r#"    <DetectorSettings DETECTOR_NAME="LOG_DETECTOR" TARGET_CHANNEL="1" RADIUS="0.05" THRESHOLD="0.0" DO_MEDIAN_FILTERING="false" DO_SUBPIXEL_LOCALIZATION="true" />
    <InitialSpotFilter feature="QUALITY" value="0.0" isabove="true" />
    <SpotFilterCollection />
    <TrackerSettings TRACKER_NAME="SPARSE_LAP_TRACKER" CUTOFF_PERCENTILE="0.9" ALTERNATIVE_LINKING_COST_FACTOR="1.05" BLOCKING_VALUE="Infinity">
      <Linking LINKING_MAX_DISTANCE="0.2">
        <FeaturePenalties />
      </Linking>
      <GapClosing ALLOW_GAP_CLOSING="false" GAP_CLOSING_MAX_DISTANCE="0.2" MAX_FRAME_GAP="2">
        <FeaturePenalties />
      </GapClosing>
      <TrackSplitting ALLOW_TRACK_SPLITTING="false" SPLITTING_MAX_DISTANCE="15.0">
        <FeaturePenalties />
      </TrackSplitting>
      <TrackMerging ALLOW_TRACK_MERGING="false" MERGING_MAX_DISTANCE="15.0">
        <FeaturePenalties />
      </TrackMerging>
    </TrackerSettings>
    <TrackFilterCollection />
    <AnalyzerCollection>
      <SpotAnalyzers>
        <Analyzer key="Spot intensity" />
      </SpotAnalyzers>
      <EdgeAnalyzers>
        <Analyzer key="Edge target" />
      </EdgeAnalyzers>
      <TrackAnalyzers>
        <Analyzer key="Track duration" />
      </TrackAnalyzers>
    </AnalyzerCollection>
  </Settings>
  <GUIState state="ConfigureViews" />
  <DisplaySettings>{{ "name": "CurrentDisplaySettings", "spotDisplayRadius": 1.0 }}</DisplaySettings>
</TrackMate>"#
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> SynthParams {
        SynthParams {
            alpha: 2.0,
            lambda: 0.5,
            speed: 3.0,
            rot_noise: 0.0,
            trans_noise: 0.0,
            pos_noise: 0.0,
            fps: 50.0,
            duration: 200.0,
        }
    }

    #[test]
    fn noise_free_heading_follows_the_drift_and_speed_is_exact() {
        let p = SynthParams {
            lambda: 0.0,
            ..base()
        };
        let tr = simulate_track(&p, 1, 0);
        let n = tr.theta.len();
        let s = tr.sign[0] as f64;
        let dtheta = tr.theta[n - 1] - tr.theta[0];
        assert!((dtheta - s * p.alpha * p.duration).abs() < 1e-9);
        // Chord of a circle of radius v/alpha over one frame; the trapezoidal rule's
        // relative error is ~(alpha h)^2 / 12 = 2e-6 here.
        let chord = (tr.x[1] - tr.x[0]).hypot(tr.y[1] - tr.y[0]);
        let r = p.speed / p.alpha;
        let exact = 2.0 * r * (p.alpha / p.fps / 2.0).sin();
        assert!((chord - exact).abs() < 1e-5 * exact, "{chord} vs {exact}");
    }

    #[test]
    fn switch_count_and_rotational_diffusion_match_the_model() {
        let p = SynthParams {
            rot_noise: 0.3,
            ..base()
        };
        let trs = simulate_tracks(&p, 20, 9);
        let switches: usize = trs.iter().map(|t| t.n_switches).sum();
        let expect = p.lambda * p.duration * 20.0;
        // Poisson: sd = sqrt(2000) ~ 45
        assert!(
            (switches as f64 - expect).abs() < 4.0 * expect.sqrt(),
            "{switches}"
        );
        // E[theta(t)^2] from the supplement's rotation-index formula, at t = 10 s.
        let t = 10.0;
        let k = (t * p.fps) as usize;
        let mut m2 = 0.0;
        let mut cnt = 0.0;
        for tr in &trs {
            let mut i = 0;
            while i + k < tr.theta.len() {
                let d = tr.theta[i + k] - tr.theta[i];
                m2 += d * d;
                cnt += 1.0;
                i += k;
            }
        }
        m2 /= cnt;
        let (a, l, dr) = (p.alpha, p.lambda, p.rot_noise);
        let exact =
            (2.0 * dr + a * a / l) * t - a * a / (2.0 * l * l) * (1.0 - (-2.0 * l * t).exp());
        assert!((m2 / exact - 1.0).abs() < 0.1, "{m2} vs {exact}");
    }

    #[test]
    fn tracks_are_reproducible_per_stream() {
        let p = base();
        let a = simulate_tracks(&p, 3, 5);
        let b = simulate_track(&p, 5, 2);
        assert_eq!(a[2].x, b.x);
        assert_ne!(a[1].x, b.x);
    }
}

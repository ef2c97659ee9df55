//! The track readers on TrackMate files as they come: session XML (File > Save) with
//! filtered, branching and gapped tracks; the "Export tracks to XML" layout; CSV in
//! other locales; inferred frame intervals; and damaged files (every truncation, bit
//! flips, absurd counts), which must give errors and never a panic.
// Helpers and imports shared with the tests that run the binary (feature `cli`).
#![cfg_attr(not(feature = "cli"), allow(unused))]

use rand::{Rng, SeedableRng};
use std::path::Path;
use tanglekit::gait::tracks::{parse_trackmate_xml, parse_tracks_csv, ReadOptions, TrackSet};
use tanglekit::gait::{self, synth, FitOptions, Methods};

/// One spot: (ID, frame, x in microns, y in microns).
type Spot = (i64, i64, f64, f64);

/// A small session in the layout TrackMate 7 saves, with the attributes it writes for
/// spots, edges and tracks (values not used by the reader are plausible constants).
/// `model_attrs` replaces the Model's unit attributes; `filtered` lists the
/// FilteredTracks (None: no such element); `nspots` is the AllSpots count attribute.
fn session(
    model_attrs: &str,
    tracks: &[(i64, Vec<(i64, i64)>)],
    spots: &[Spot],
    filtered: Option<&[i64]>,
    nspots: &str,
) -> String {
    let dt = 0.5;
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<TrackMate version=\"7.11.1\">\n");
    s.push_str("  <Log>TrackMate v7.11.1 started on:\nFri, 4 Oct 2024 10:02:11\nStarting detection process using 2 threads.\n</Log>\n");
    s.push_str(&format!("  <Model {model_attrs}>\n"));
    s.push_str("    <FeatureDeclarations>\n      <SpotFeatures>\n        <Feature feature=\"QUALITY\" name=\"Quality\" shortname=\"Quality\" dimension=\"QUALITY\" isint=\"false\" />\n        <Feature feature=\"POSITION_X\" name=\"X\" shortname=\"X\" dimension=\"POSITION\" isint=\"false\" />\n      </SpotFeatures>\n    </FeatureDeclarations>\n");
    s.push_str(&format!("    <AllSpots nspots=\"{nspots}\">\n"));
    let mut frames: Vec<i64> = spots.iter().map(|p| p.1).collect();
    frames.sort();
    frames.dedup();
    for f in frames {
        s.push_str(&format!("      <SpotsInFrame frame=\"{f}\">\n"));
        for &(id, fr, x, y) in spots.iter().filter(|p| p.1 == f) {
            s.push_str(&format!(
                "        <Spot ID=\"{id}\" name=\"ID{id}\" STD_INTENSITY_CH1=\"23.1\" QUALITY=\"41.7\" POSITION_T=\"{:.1}\" MAX_INTENSITY_CH1=\"220.0\" TOTAL_INTENSITY_CH1=\"30511.0\" CONTRAST_CH1=\"0.39\" FRAME=\"{fr}\" MEDIAN_INTENSITY_CH1=\"137.0\" VISIBILITY=\"1\" RADIUS=\"25.0\" MIN_INTENSITY_CH1=\"71.0\" SNR_CH1=\"2.7\" POSITION_X=\"{x:.3}\" POSITION_Y=\"{y:.3}\" POSITION_Z=\"0.0\" MEAN_INTENSITY_CH1=\"140.2\" />\n",
                fr as f64 * dt
            ));
        }
        s.push_str("      </SpotsInFrame>\n");
    }
    s.push_str("    </AllSpots>\n    <AllTracks>\n");
    for (tid, edges) in tracks {
        s.push_str(&format!(
            "      <Track name=\"Track_{tid}\" TRACK_ID=\"{tid}\" TRACK_INDEX=\"{tid}\" NUMBER_SPOTS=\"{}\" NUMBER_GAPS=\"0\" NUMBER_SPLITS=\"0\" NUMBER_MERGES=\"0\" NUMBER_COMPLEX=\"0\" LONGEST_GAP=\"0\" TRACK_DURATION=\"2.5\" TRACK_START=\"0.0\" TRACK_STOP=\"2.5\" TRACK_DISPLACEMENT=\"5000.0\">\n",
            edges.len() + 1
        ));
        for &(a, b) in edges {
            s.push_str(&format!(
                "        <Edge SPOT_SOURCE_ID=\"{a}\" SPOT_TARGET_ID=\"{b}\" LINK_COST=\"12.5\" DIRECTIONAL_CHANGE_RATE=\"0.0\" SPEED=\"2000.0\" DISPLACEMENT=\"1000.0\" EDGE_TIME=\"0.25\" EDGE_X_LOCATION=\"500.0\" EDGE_Y_LOCATION=\"0.0\" EDGE_Z_LOCATION=\"0.0\" />\n"
            ));
        }
        s.push_str("      </Track>\n");
    }
    s.push_str("    </AllTracks>\n");
    if let Some(f) = filtered {
        s.push_str("    <FilteredTracks>\n");
        for id in f {
            s.push_str(&format!("      <TrackID TRACK_ID=\"{id}\" />\n"));
        }
        s.push_str("    </FilteredTracks>\n");
    }
    s.push_str("  </Model>\n  <Settings>\n    <ImageData filename=\"worms.tif\" folder=\"/data/\" width=\"1024\" height=\"1024\" nslices=\"1\" nframes=\"6\" pixelwidth=\"10.0\" pixelheight=\"10.0\" voxeldepth=\"1.0\" timeinterval=\"0.5\" />\n    <BasicSettings xstart=\"0\" xend=\"1023\" ystart=\"0\" yend=\"1023\" zstart=\"0\" zend=\"0\" tstart=\"0\" tend=\"5\" />\n    <DetectorSettings DETECTOR_NAME=\"LOG_DETECTOR\" TARGET_CHANNEL=\"1\" RADIUS=\"25.0\" THRESHOLD=\"0.0\" DO_MEDIAN_FILTERING=\"false\" DO_SUBPIXEL_LOCALIZATION=\"true\" />\n    <InitialSpotFilter feature=\"QUALITY\" value=\"0.0\" isabove=\"true\" />\n    <SpotFilterCollection />\n    <TrackerSettings TRACKER_NAME=\"SPARSE_LAP_TRACKER\" CUTOFF_PERCENTILE=\"0.9\" ALTERNATIVE_LINKING_COST_FACTOR=\"1.05\" BLOCKING_VALUE=\"Infinity\">\n      <Linking LINKING_MAX_DISTANCE=\"1500.0\">\n        <FeaturePenalties />\n      </Linking>\n    </TrackerSettings>\n    <TrackFilterCollection>\n      <Filter feature=\"NUMBER_SPOTS\" value=\"5.0\" isabove=\"true\" />\n    </TrackFilterCollection>\n  </Settings>\n  <GUIState state=\"ConfigureViews\" />\n  <DisplaySettings>{ \"name\": \"CurrentDisplaySettings\", \"spotDisplayRadius\": 1.0 }</DisplaySettings>\n</TrackMate>\n");
    s
}

/// Four tracks: 0 straight (6 spots, one edge written target-first), 1 filtered out,
/// 2 splitting at its third spot into two branches, 3 with a gap-closing edge over
/// frame 3; plus one spot on no track. x = frame mm (in microns), y tells tracks apart.
fn fixture(model_attrs: &str, filtered: Option<&[i64]>, nspots: &str) -> String {
    let mut spots: Vec<Spot> = Vec::new();
    let mut tracks = Vec::new();
    // Track 0: IDs 100..105.
    for f in 0..6 {
        spots.push((100 + f, f, 1000.0 * f as f64, 0.0));
    }
    // The second edge is written target-first, which a reader must orient by frame.
    tracks.push((
        0,
        vec![(100, 101), (102, 101), (102, 103), (103, 104), (104, 105)],
    ));
    // Track 1 (filtered out): IDs 200..203.
    for f in 0..4 {
        spots.push((200 + f, f, 1000.0 * f as f64, 5000.0));
    }
    tracks.push((1, vec![(200, 201), (201, 202), (202, 203)]));
    // Track 2: trunk 300..302 (frames 0-2), branch 310..311 (frames 3-4) and branch
    // 320..322 (frames 3-5).
    for f in 0..3 {
        spots.push((300 + f, f, 1000.0 * f as f64, 10000.0));
    }
    spots.push((310, 3, 3000.0, 11000.0));
    spots.push((311, 4, 4000.0, 11000.0));
    for f in 3..6 {
        spots.push((320 + f - 3, f, 1000.0 * f as f64, 9000.0));
    }
    tracks.push((
        2,
        vec![
            (300, 301),
            (301, 302),
            (302, 310),
            (310, 311),
            (302, 320),
            (320, 321),
            (321, 322),
        ],
    ));
    // Track 3: frames 0, 1, 2, 4, 5.
    for f in [0, 1, 2, 4, 5] {
        spots.push((400 + f, f, 1000.0 * f as f64, 20000.0));
    }
    tracks.push((3, vec![(400, 401), (401, 402), (402, 404), (404, 405)]));
    // A spot on no track.
    spots.push((999, 2, 0.0, 0.0));
    session(model_attrs, &tracks, &spots, filtered, nspots)
}

const UNITS: &str = "spatialunits=\"micron\" timeunits=\"sec\"";

fn read(xml: &str) -> tanglekit::Result<TrackSet> {
    parse_trackmate_xml(xml, Path::new("session.xml"), &ReadOptions::default())
}

fn track(ts: &TrackSet, id: i64) -> &gait::tracks::Track {
    ts.tracks.iter().find(|t| t.id == id).unwrap_or_else(|| {
        panic!(
            "no track {id}: {:?}",
            ts.tracks.iter().map(|t| t.id).collect::<Vec<_>>()
        )
    })
}

#[test]
fn session_xml_reads_filtered_tracks_cuts_branches_and_keeps_units() {
    let ts = read(&fixture(UNITS, Some(&[0, 2, 3]), "24")).unwrap();
    assert!((ts.dt - 0.5).abs() < 1e-12, "dt {}", ts.dt);
    assert!(!ts.dt_inferred);
    // Tracks 0 and 3, track 2's trunk as 2 and its branches as 4 and 5 (numbered after
    // the largest TRACK_ID, 3, in order of their first spot's frame then ID); track 1
    // is filtered out.
    let ids: Vec<i64> = ts.tracks.iter().map(|t| t.id).collect();
    assert_eq!(ids, vec![0, 2, 3, 4, 5]);
    assert_eq!(ts.tracks.len(), 5);
    assert_eq!(ts.n_spots(), 6 + 3 + 5 + 2 + 3);

    let t0 = track(&ts, 0);
    assert!(t0.usable, "{:?}", t0.warnings);
    assert_eq!(t0.segments.len(), 1);
    // Microns to mm; the target-first edge is oriented by frame.
    assert_eq!(t0.segments[0].x, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    assert!((t0.duration - 2.5).abs() < 1e-12);
    assert!(t0.warnings.is_empty(), "{:?}", t0.warnings);

    let trunk = track(&ts, 2);
    assert_eq!(trunk.segments[0].x, vec![0.0, 1.0, 2.0]);
    assert_eq!(trunk.segments[0].y, vec![10.0; 3]);
    let b1 = track(&ts, 4);
    assert_eq!(b1.segments[0].start_frame, 3);
    assert_eq!(b1.segments[0].y, vec![11.0, 11.0]);
    let b2 = track(&ts, 5);
    assert_eq!(b2.segments[0].x, vec![3.0, 4.0, 5.0]);
    assert_eq!(b2.segments[0].y, vec![9.0; 3]);
    for t in [trunk, b1, b2] {
        assert!(
            t.warnings
                .iter()
                .any(|w| w.contains("of 3 of TrackMate track 2 ('Track_2')")),
            "{:?}",
            t.warnings
        );
    }
    assert!(
        ts.warnings.iter().any(|w| w
            .contains("1 branching tracks (splits or merges at 1 spots) cut into 3 linear pieces")),
        "{:?}",
        ts.warnings
    );

    // The gap-closing edge leaves two segments.
    let t3 = track(&ts, 3);
    assert_eq!(t3.segments.len(), 2);
    assert_eq!(t3.segments[1].start_frame, 4);
    assert_eq!(t3.n_spots, 5);

    // Track 1's 4 spots and the stray spot are not read.
    assert!(
        ts.warnings
            .iter()
            .any(|w| w.contains("5 of 24 spots in <AllSpots> are on no filtered track")),
        "{:?}",
        ts.warnings
    );
    // Units stated: no unit warnings.
    assert!(
        !ts.warnings.iter().any(|w| w.contains("units")),
        "{:?}",
        ts.warnings
    );
}

#[test]
fn session_without_filtered_tracks_reads_all_with_a_note() {
    let ts = read(&fixture(UNITS, None, "24")).unwrap();
    assert_eq!(ts.tracks.len(), 6);
    assert_eq!(ts.n_spots(), 6 + 4 + 3 + 5 + 2 + 3);
    assert!(
        ts.warnings
            .iter()
            .any(|w| w.contains("no <FilteredTracks>: all 4 tracks")),
        "{:?}",
        ts.warnings
    );
}

#[test]
fn session_units_and_frame_interval_come_from_the_file_or_the_options() {
    // Millimetres and milliseconds: timeinterval 0.5 ms.
    let ts = read(&fixture(
        "spatialunits=\"mm\" timeunits=\"ms\"",
        Some(&[0]),
        "24",
    ))
    .unwrap();
    assert!((ts.dt - 0.5e-3).abs() < 1e-15);
    assert_eq!(track(&ts, 0).segments[0].x[1], 1000.0);
    // Pixels need --pixel-size; the error names the element and attribute.
    let px = fixture("spatialunits=\"pixel\" timeunits=\"sec\"", Some(&[0]), "24");
    let err = read(&px).unwrap_err().to_string();
    assert!(err.contains("session.xml"), "{err}");
    let model_line = px[..px.find("<Model").unwrap()].matches('\n').count() + 1;
    assert!(
        err.contains(&format!(
            "line {model_line}, <Model> attribute spatialunits"
        )),
        "{err}"
    );
    assert!(err.contains("--pixel-size"), "{err}");
    assert!(!err.contains("units row"), "{err}");
    let ts = parse_trackmate_xml(
        &px,
        Path::new("session.xml"),
        &ReadOptions {
            pixel_size: Some(0.01),
            frame_interval: Some(0.25),
        },
    )
    .unwrap();
    assert!((track(&ts, 0).segments[0].x[2] - 20.0).abs() < 1e-9);
    assert!((ts.dt - 0.25).abs() < 1e-15);
    // An unknown unit names the attribute.
    let err = read(&fixture(
        "spatialunits=\"furlong\" timeunits=\"sec\"",
        None,
        "24",
    ))
    .unwrap_err()
    .to_string();
    assert!(err.contains("<Model> attribute spatialunits"), "{err}");
    assert!(err.contains("furlong"), "{err}");
    // Empty units warn, as an empty "( )" units cell does in a CSV.
    let ts = read(&fixture(
        "spatialunits=\"\" timeunits=\"\"",
        Some(&[0]),
        "24",
    ))
    .unwrap();
    assert!(
        ts.warnings
            .iter()
            .any(|w| w.contains("empty <Model> attribute spatialunits: positions taken as mm")),
        "{:?}",
        ts.warnings
    );
    assert!(
        ts.warnings
            .iter()
            .any(|w| w.contains("empty <Model> attribute timeunits: times taken as seconds")),
        "{:?}",
        ts.warnings
    );
    assert_eq!(track(&ts, 0).segments[0].x[1], 1000.0);
    // Times in frames need --frame-interval.
    let err = read(&fixture(
        "spatialunits=\"mm\" timeunits=\"frame\"",
        None,
        "24",
    ))
    .unwrap_err()
    .to_string();
    assert!(err.contains("<Model> attribute timeunits"), "{err}");
    assert!(err.contains("--frame-interval"), "{err}");
}

#[test]
fn huge_count_attributes_are_not_trusted() {
    let normal = read(&fixture(UNITS, Some(&[0, 2, 3]), "24")).unwrap();
    for nspots in [
        "18446744073709551615",
        "999999999999999999999999",
        "-5",
        "NaN",
    ] {
        let xml = fixture(UNITS, Some(&[0, 2, 3]), nspots)
            .replace("NUMBER_SPOTS=\"", "NUMBER_SPOTS=\"99999999999");
        let ts = read(&xml).unwrap();
        assert_eq!(ts.n_spots(), normal.n_spots());
        assert_eq!(ts.tracks.len(), normal.tracks.len());
    }
    // Spot IDs spread over the whole i64 range (no dense lookup table is built).
    let spots = [
        (i64::MIN, 0, 0.0, 0.0),
        (i64::MAX, 1, 1000.0, 0.0),
        (0, 2, 2000.0, 0.0),
    ];
    let xml = session(
        UNITS,
        &[(7, vec![(i64::MIN, i64::MAX), (i64::MAX, 0)])],
        &spots,
        Some(&[7]),
        "3",
    );
    let ts = read(&xml).unwrap();
    assert_eq!(ts.tracks[0].segments[0].x, vec![0.0, 1.0, 2.0]);
}

#[test]
fn inconsistent_sessions_are_errors_naming_the_element() {
    let good = fixture(UNITS, Some(&[0, 2, 3]), "24");
    let cases = [
        (
            good.replace("SPOT_TARGET_ID=\"405\"", "SPOT_TARGET_ID=\"4050\""),
            "<Edge> attribute SPOT_TARGET_ID",
            "spot ID 4050",
        ),
        (
            good.replace("SPOT_SOURCE_ID=\"404\"", "SPOT_SOURCE_ID=\"x\""),
            "<Edge> attribute SPOT_SOURCE_ID",
            "numeric SPOT_SOURCE_ID",
        ),
        (
            good.replace("ID=\"999\"", "ID=\"100\""),
            "<Spot> attribute ID",
            "spot ID 100 appears twice",
        ),
        (
            good.replace("TRACK_ID=\"3\" TRACK_INDEX", "TRACK_ID=\"0\" TRACK_INDEX"),
            "<Track> attribute TRACK_ID",
            "TRACK_ID 0 appears twice",
        ),
        (
            good.replace("<AllTracks>", "<NoTracks>")
                .replace("</AllTracks>", "</NoTracks>"),
            "<Model>",
            "no <AllTracks>",
        ),
        (
            good.replace(
                "POSITION_Y=\"0.000\" POSITION_Z",
                "POSITION_Y=0.000 POSITION_Z",
            ),
            "<Spot>",
            "not in quotes",
        ),
        (
            good.replace("</Track>\n    </AllTracks>", "</Track>\n    </Tracks>"),
            "line",
            "malformed XML",
        ),
    ];
    for (xml, place, problem) in cases {
        let err = read(&xml).unwrap_err().to_string();
        assert!(err.starts_with("session.xml: line "), "{err}");
        assert!(err.contains(place), "{place}: {err}");
        assert!(err.contains(problem), "{problem}: {err}");
        assert!(err.contains("again"), "{err}");
    }
    // A filter that keeps nothing says so.
    let err = read(&fixture(UNITS, Some(&[]), "24"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("none of the 4 tracks"), "{err}");
    // A spot without coordinates on a read track is dropped with its line.
    let xml = good.replace(
        "POSITION_X=\"2000.000\" POSITION_Y=\"20000.000\"",
        "POSITION_Y=\"20000.000\"",
    );
    let ts = read(&xml).unwrap();
    let t3 = track(&ts, 3);
    assert_eq!(t3.n_spots, 4);
    let line = xml[..xml.find("ID=\"402\"").unwrap()].matches('\n').count() + 1;
    assert!(
        t3.warnings
            .iter()
            .any(|w| w.starts_with(&format!("line {line}: <Spot ID=\"402\">"))),
        "{:?}",
        t3.warnings
    );
}

/// The byte offset where the root element has been closed: any cut before it loses
/// part of the document.
fn root_end(xml: &str, root: &str) -> usize {
    xml.rfind(&format!("</{root}>")).unwrap() + root.len() + 3
}

#[test]
fn every_truncation_of_a_session_is_an_error_naming_the_file_and_line() {
    let xml = fixture(UNITS, Some(&[0, 2, 3]), "24");
    let bytes = xml.as_bytes();
    let end = root_end(&xml, "TrackMate");
    let mut n_err = 0;
    for k in 0..end {
        match parse_trackmate_xml(&bytes[..k], Path::new("cut.xml"), &ReadOptions::default()) {
            Ok(ts) => panic!(
                "cut at byte {k} of {end} accepted: {} tracks",
                ts.tracks.len()
            ),
            Err(e) => {
                let m = e.to_string();
                assert!(m.starts_with("cut.xml: line "), "cut at {k}: {m}");
                n_err += 1;
            }
        }
    }
    assert_eq!(n_err, end);
    // Past the closing tag the document is complete.
    assert!(
        parse_trackmate_xml(&bytes[..end], Path::new("cut.xml"), &ReadOptions::default()).is_ok()
    );
    // Cut after an edge: the message names the element the file ends inside.
    let cut = xml.find("<Edge SPOT_SOURCE_ID=\"402\"").unwrap();
    let err = parse_trackmate_xml(&bytes[..cut], Path::new("cut.xml"), &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("the file ends inside <Track>"), "{err}");
    assert!(err.contains("cut short"), "{err}");
}

/// The "Export tracks to XML" layout, as TrackMate writes it.
fn simple_export(space_units: &str) -> String {
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<Tracks nTracks="3" spaceUnits="{space_units}" frameInterval="0.5" timeUnits="sec" generationDateTime="Fri, 4 Oct 2024 10:02:11" from="TrackMate v7.11.1">
  <particle nSpots="3">
    <detection t="1" x="1000.0" y="0.0" z="0.0" />
    <detection t="0" x="0.0" y="0.0" z="0.0" />
    <detection t="2" x="2000.0" y="0.0" z="0.0" />
  </particle>
  <particle nSpots="2">
    <detection t="0" x="bad" y="0.0" z="0.0" />
    <detection t="1" x="3.0" y="0.0" z="0.0" />
  </particle>
  <particle nSpots="2">
    <detection t="4" x="3.0" y="1.0" z="0.0" />
    <detection t="5" x="3.0" y="2.0" z="0.0" />
  </particle>
</Tracks>
"#
    )
}

#[test]
fn track_export_xml_reads_as_before_and_every_truncation_is_an_error() {
    let xml = simple_export("micron");
    let ts = read(&xml).unwrap();
    assert_eq!(ts.tracks.len(), 3);
    assert!((ts.dt - 0.5).abs() < 1e-12);
    assert_eq!(ts.tracks[0].segments[0].x, vec![0.0, 1.0, 2.0]);
    assert_eq!(ts.tracks[1].n_spots, 1);
    assert!(
        ts.tracks[1].warnings[0].starts_with("line 9: <detection>"),
        "{:?}",
        ts.tracks[1].warnings
    );
    let end = root_end(&xml, "Tracks");
    for k in 0..end {
        let r = parse_trackmate_xml(
            &xml.as_bytes()[..k],
            Path::new("t.xml"),
            &ReadOptions::default(),
        );
        let e = r
            .err()
            .unwrap_or_else(|| panic!("cut at byte {k} accepted"));
        assert!(e.to_string().starts_with("t.xml: line "), "{e}");
    }
    // An empty spaceUnits warns; a missing frameInterval names the attribute.
    let ts = read(&simple_export("")).unwrap();
    assert!(
        ts.warnings
            .iter()
            .any(|w| w.contains("empty <Tracks> attribute spaceUnits")),
        "{:?}",
        ts.warnings
    );
    let err = read(&xml.replace("frameInterval=\"0.5\"", ""))
        .unwrap_err()
        .to_string();
    assert!(err.contains("<Tracks> attribute frameInterval"), "{err}");
    assert!(err.contains("--frame-interval"), "{err}");
    // Neither layout: the root element is named.
    let err = read("<?xml version=\"1.0\"?>\n<Experiment/>\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("<Experiment/>"), "{err}");
    let err = read("<Experiment><a/></Experiment>")
        .unwrap_err()
        .to_string();
    assert!(err.contains("root element <Experiment>"), "{err}");
}

/// Flip random bits (seeded) of a valid file and read it: the reader must return,
/// never panic; what it accepts must not hold more spots than the file did.
fn bit_flips(name: &str, good: &[u8], n: usize, read: impl Fn(&[u8]) -> Option<usize>) {
    let max_spots = read(good).expect("the unmutated file reads");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10);
    let (mut ok, mut err) = (0, 0);
    for _ in 0..n {
        let mut b = good.to_vec();
        for _ in 0..rng.gen_range(1..=4) {
            let i = rng.gen_range(0..b.len());
            b[i] ^= 1 << rng.gen_range(0..8);
        }
        match read(&b) {
            Some(spots) => {
                assert!(
                    spots <= max_spots + 1,
                    "{name}: {spots} spots from {max_spots}"
                );
                ok += 1;
            }
            None => err += 1,
        }
    }
    // Both outcomes occur: the mutations are neither all harmless nor all fatal.
    assert!(ok > 0 && err > 0, "{name}: {ok} accepted, {err} refused");
}

#[test]
fn bit_flips_never_panic() {
    let session = fixture(UNITS, Some(&[0, 2, 3]), "24");
    let xml = |b: &[u8]| {
        parse_trackmate_xml(b, Path::new("f.xml"), &ReadOptions::default())
            .ok()
            .map(|t| t.n_spots())
    };
    bit_flips("session", session.as_bytes(), 3000, xml);
    bit_flips("export", simple_export("micron").as_bytes(), 3000, xml);
    let csv = tm7_csv();
    bit_flips("csv", csv.as_bytes(), 3000, |b| {
        parse_tracks_csv(b, Path::new("f.csv"), &ReadOptions::default())
            .ok()
            .map(|t| t.n_spots())
    });
}

fn tm7_csv() -> String {
    let mut s = String::from(
        "LABEL,ID,TRACK_ID,QUALITY,POSITION_X,POSITION_Y,POSITION_Z,POSITION_T,FRAME\n\
Label,Spot ID,Track ID,Quality,X,Y,Z,T,Frame\n\
Label,Spot ID,Track ID,Quality,X,Y,Z,T,Frame\n\
,,,(quality),(micron),(micron),(micron),(sec),\n",
    );
    for tr in 0..3 {
        for f in 0..8 {
            s.push_str(&format!(
                "ID{0},{0},{tr},1.0,{1}.0,{2}.5,0.0,{3},{f}\n",
                tr * 100 + f,
                1000 * f,
                100 * tr,
                f as f64 * 0.25
            ));
        }
    }
    s
}

#[test]
fn every_truncation_of_a_csv_is_read_or_refused_without_panic() {
    let csv = tm7_csv();
    let full = parse_tracks_csv(csv.as_bytes(), Path::new("f.csv"), &ReadOptions::default())
        .unwrap()
        .n_spots();
    assert_eq!(full, 24);
    let header_end = csv.match_indices('\n').nth(3).unwrap().0 + 1;
    for k in 0..csv.len() {
        match parse_tracks_csv(
            &csv.as_bytes()[..k],
            Path::new("f.csv"),
            &ReadOptions::default(),
        ) {
            // A CSV cut between rows is a valid shorter file; cut inside a row, the
            // last row is dropped or read short. Never more spots than rows begun.
            Ok(ts) => {
                assert!(k > header_end, "cut at {k} inside the header accepted");
                let rows_begun = csv[header_end..k].matches('\n').count() + 1;
                assert!(ts.n_spots() <= rows_begun, "cut at {k}: {}", ts.n_spots());
            }
            Err(e) => assert!(e.to_string().starts_with("f.csv: "), "{e}"),
        }
    }
}

#[test]
fn an_empty_time_unit_cell_warns_like_a_missing_one() {
    let stated = parse_tracks_csv(
        tm7_csv().as_bytes(),
        Path::new("f.csv"),
        &ReadOptions::default(),
    )
    .unwrap();
    assert!(
        !stated.warnings.iter().any(|w| w.contains("no time unit")),
        "{:?}",
        stated.warnings
    );
    let empty = tm7_csv().replace("(micron),(sec),", "(micron),( ),");
    let ts = parse_tracks_csv(
        empty.as_bytes(),
        Path::new("f.csv"),
        &ReadOptions::default(),
    )
    .unwrap();
    assert!(
        ts.warnings
            .iter()
            .any(|w| w.contains("no time unit in the file: times taken as seconds")),
        "{:?}",
        ts.warnings
    );
    // Taken as seconds, so the same times as the file stating (sec).
    assert!((ts.dt - stated.dt).abs() < 1e-12 && (ts.dt - 0.25).abs() < 1e-12);
}

#[test]
fn semicolon_and_tab_separated_files_are_read() {
    let comma = "track,t,x,y\n1,0.0,0.5,0\n1,0.1,1.5,0\n1,0.2,2.5,0\n";
    let want = parse_tracks_csv(
        comma.as_bytes(),
        Path::new("c.csv"),
        &ReadOptions::default(),
    )
    .unwrap();
    // A European-locale spreadsheet: semicolons and decimal commas.
    let semi = "track;t;x;y\n1;0,0;0,5;0\n1;0,1;1,5;0\n1;0,2;2,5;0\n";
    let tab = comma.replace(',', "\t");
    for (name, text) in [("s.csv", semi.to_string()), ("t.tsv", tab)] {
        let ts = parse_tracks_csv(text.as_bytes(), Path::new(name), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!((ts.dt - want.dt).abs() < 1e-12, "{name}");
        assert_eq!(ts.tracks[0].segments, want.tracks[0].segments, "{name}");
    }
    // Space-separated columns are named in the error.
    let err = parse_tracks_csv(
        b"track t x y\n1 0 0 0\n",
        Path::new("w.txt"),
        &ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("one comma-separated column 'track t x y'"),
        "{err}"
    );
}

#[test]
fn a_few_bad_tracks_do_not_set_the_frame_interval() {
    // Ten tracks at 0.1 s, and one whose 20 extra rows run backwards between its
    // frames (t = 9.96, 9.86, ...): the smallest-plausible-step rule took 0.06 s from
    // them and put every track off the frame grid.
    let mut csv = String::from("track,t,x,y\n");
    for tr in 0..11 {
        for f in 0..100 {
            csv.push_str(&format!("{tr},{:.2},{f}.0,{tr}.0\n", f as f64 * 0.1));
        }
    }
    for k in 0..20 {
        csv.push_str(&format!("10,{:.2},50.0,10.0\n", 9.96 - 0.1 * k as f64));
    }
    let ts = parse_tracks_csv(csv.as_bytes(), Path::new("p.csv"), &ReadOptions::default()).unwrap();
    assert!((ts.dt - 0.1).abs() < 1e-9, "dt = {}", ts.dt);
    assert!(ts.dt_inferred);
    let usable: Vec<i64> = ts
        .tracks
        .iter()
        .filter(|t| t.usable)
        .map(|t| t.id)
        .collect();
    assert_eq!(usable, (0..10).collect::<Vec<i64>>());
    let bad = track(&ts, 10);
    assert!(
        bad.warnings
            .iter()
            .any(|w| w.contains("20 spots off the frame grid")),
        "{:?}",
        bad.warnings
    );
}

#[test]
fn globally_reversed_time_is_named_without_the_frame_interval_hint() {
    let mut csv = String::from("TRACK_ID,POSITION_X,POSITION_Y,POSITION_T,FRAME\n");
    for tr in 0..3 {
        for f in 0..10 {
            csv.push_str(&format!("{tr},{f},0,{:.1},{f}\n", 9.0 - f as f64));
        }
    }
    let err = parse_tracks_csv(csv.as_bytes(), Path::new("r.csv"), &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("time decreases as the frame number increases in 3 of 3 tracks"),
        "{err}"
    );
    assert!(!err.contains("--frame-interval"), "{err}");
}

#[test]
fn synthetic_session_round_trips_and_fits_like_the_csv() {
    let p = synth::SynthParams {
        alpha: 2.0,
        lambda: 0.5,
        speed: 3.0,
        rot_noise: 0.1,
        trans_noise: 0.0,
        pos_noise: 0.001,
        fps: 30.0,
        duration: 20.0,
    };
    // Ten tracks make a 5 MB file, large enough for the threaded attribute reading.
    let trs = synth::simulate_tracks(&p, 10, 4);
    let mut xml = Vec::new();
    synth::write_trackmate_session_xml(&mut xml, &trs, p.fps).unwrap();
    let mut csv = Vec::new();
    synth::write_trackmate_csv(&mut csv, &trs, p.fps).unwrap();
    let a = parse_trackmate_xml(&xml, Path::new("s.xml"), &ReadOptions::default()).unwrap();
    // The CSV with the interval given, so both sets share dt to the last bit.
    let b = parse_tracks_csv(
        &csv,
        Path::new("s.csv"),
        &ReadOptions {
            pixel_size: None,
            frame_interval: Some(1.0 / 30.0),
        },
    )
    .unwrap();
    assert_eq!(a.dt, b.dt);
    assert_eq!(a.dt, 1.0 / 30.0);
    assert!(xml.len() > 4 << 20, "{} bytes", xml.len());
    assert_eq!(a.tracks.len(), 10);
    assert_eq!(a.n_spots(), 10 * 601);
    for ((ta, tb), tr) in a.tracks.iter().zip(&b.tracks).zip(&trs) {
        assert_eq!(ta.id, tb.id);
        assert_eq!(ta.segments.len(), 1);
        for (u, v) in ta.segments[0].x.iter().zip(&tr.x) {
            assert!((u - v).abs() < 1e-8);
        }
        assert_eq!(ta.segments[0].x, tb.segments[0].x);
        assert_eq!(ta.segments[0].y, tb.segments[0].y);
        assert!((ta.duration - 20.0).abs() < 1e-9);
    }
    let opts = FitOptions {
        methods: Methods::parse("paper").unwrap(),
        cutoff: Some(1.5),
        cutoff_scan: vec![],
        ..Default::default()
    };
    let fa = gait::fit_trackset(&a, &opts);
    let fb = gait::fit_trackset(&b, &opts);
    for (x, y) in fa.iter().zip(&fb) {
        let (u, v) = (
            x.paper.as_ref().unwrap().0.alpha,
            y.paper.as_ref().unwrap().0.alpha,
        );
        assert_eq!(u, v);
    }
}

#[test]
fn a_damaged_spot_deep_in_a_large_session_is_named_by_its_line() {
    let p = synth::SynthParams {
        alpha: 2.0,
        lambda: 0.5,
        speed: 3.0,
        rot_noise: 0.0,
        trans_noise: 0.0,
        pos_noise: 0.0,
        fps: 30.0,
        duration: 20.0,
    };
    let mut xml = Vec::new();
    synth::write_trackmate_session_xml(&mut xml, &synth::simulate_tracks(&p, 10, 1), p.fps)
        .unwrap();
    let mut text = String::from_utf8(xml).unwrap();
    // Spot 4567 (frame 456, track 7) loses the '=' of one coordinate, and an edge
    // later in the file loses its target: the earlier damage is reported.
    let at = text.find("<Spot ID=\"4567\"").unwrap();
    let x = at + text[at..].find("POSITION_X=\"").unwrap();
    text.replace_range(x..x + 12, "POSITION_X \"");
    let e = text.find("SPOT_TARGET_ID=\"5000\"").unwrap();
    text.replace_range(e..e + 22, "SPOT_TARGET_ID=\"none\"");
    let line = text[..at].matches('\n').count() + 1;
    let err = parse_trackmate_xml(&text, Path::new("big.xml"), &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with(&format!(
            "big.xml: line {line}, <Spot>: malformed attribute"
        )),
        "line {line}: {err}"
    );
}

#[test]
fn the_longest_run_warning_uses_the_duration_in_gait_json() {
    // 40 frames at 30 fps: 39 steps, 1.3 s from the first spot to the last.
    let csv: String = std::iter::once("track,t,x,y\n".to_string())
        .chain((0..40).map(|f| {
            format!(
                "1,{:.6},{:.4},{:.4}\n",
                f as f64 / 30.0,
                (f as f64 * 0.3).sin(),
                f as f64 * 0.1
            )
        }))
        .collect();
    let ts = parse_tracks_csv(
        csv.as_bytes(),
        Path::new("l.csv"),
        &ReadOptions {
            pixel_size: None,
            frame_interval: Some(1.0 / 30.0),
        },
    )
    .unwrap();
    let opts = FitOptions {
        methods: Methods::parse("paper").unwrap(),
        cutoff: Some(1.5),
        cutoff_scan: vec![],
        ..Default::default()
    };
    let f = gait::fit_track(&ts.tracks[0], ts.dt, &opts);
    assert!((f.duration - 1.3).abs() < 1e-9, "{}", f.duration);
    assert!(
        f.warnings.iter().any(|w| w.contains("longest run 1.300 s")),
        "{:?}",
        f.warnings
    );
}

#[cfg(feature = "cli")]
#[test]
fn fit_gait_reads_a_session_file_and_refuses_a_truncated_one() {
    let dir = std::env::temp_dir().join(format!("tk-trackmate-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let tk = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_tanglekit"))
            .args(args)
            .output()
            .expect("run tanglekit")
    };
    let xml = dir.join("session.xml");
    let o = tk(&[
        "synth-tracks",
        "--alpha",
        "2",
        "--lambda",
        "0.5",
        "--speed",
        "3",
        "--fps",
        "30",
        "--duration",
        "20",
        "--count",
        "3",
        "--format",
        "trackmate-xml",
        "--out",
        xml.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("fit");
    let o = tk(&[
        "fit-gait",
        xml.to_str().unwrap(),
        "--method",
        "paper",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("gait.json")).unwrap()).unwrap();
    assert_eq!(v["n_tracks_read"], 3);
    assert_eq!(v["n_spots_read"], 3 * 601);

    // Cut mid-file: an error naming the file and line, and no output directory.
    let text = std::fs::read(&xml).unwrap();
    let cut = dir.join("cut.xml");
    std::fs::write(&cut, &text[..text.len() / 2]).unwrap();
    let out2 = dir.join("fit-cut");
    let o = tk(&[
        "fit-gait",
        cut.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cut.xml: line "), "{err}");
    assert!(!out2.exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_session_saved_on_windows_reads_the_same() {
    // A byte-order mark and CRLF line ends, as Fiji on Windows may write.
    let unix = fixture(UNITS, Some(&[0, 2, 3]), "24");
    let windows = format!("\u{feff}{}", unix.replace('\n', "\r\n"));
    let (a, b) = (read(&unix).unwrap(), read(&windows).unwrap());
    assert_eq!(a.tracks, b.tracks);
    assert_eq!(a.dt, b.dt);
    // Line numbers still count lines.
    let xml = windows.replace(
        "POSITION_X=\"2000.000\" POSITION_Y=\"20000.000\"",
        "POSITION_Y=\"20000.000\"",
    );
    let line = xml[..xml.find("ID=\"402\"").unwrap()].matches('\n').count() + 1;
    let ts = read(&xml).unwrap();
    assert!(
        track(&ts, 3)
            .warnings
            .iter()
            .any(|w| w.starts_with(&format!("line {line}:"))),
        "{:?}",
        track(&ts, 3).warnings
    );
}

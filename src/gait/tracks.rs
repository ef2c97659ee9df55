//! Reading worm-head tracks: TrackMate spot CSV (one header row, or TrackMate 7's four
//! header rows of names, long names, short names and units), a plain `track,t,x,y` CSV,
//! TrackMate's session XML (File > Save) and its "Export tracks to XML" layout (see
//! [`parse_trackmate_xml`]).
//!
//! Everything is converted on the way in to millimetres and seconds on a uniform frame
//! grid of spacing `dt`, because both estimators work on evenly sampled positions.
//!
//! Conventions, chosen so a user can predict what happens to imperfect data:
//! - Columns are found by name (case-insensitive), never by position.
//! - Rows may come in any order; spots are sorted by frame within each track. Spots
//!   without a track (empty or `None` TRACK_ID) are ignored and counted.
//! - Missing frames are **not interpolated** (interpolation would invent straight,
//!   non-turning steps and bias the turning rate down): a track is split at every gap
//!   into contiguous segments, and the estimators fit all segments of a track jointly
//!   (pooled statistics, summed log-likelihood).
//! - Two spots on the same frame of one track make that track unusable (a warning,
//!   the track is reported but not fitted); the other tracks are unaffected.
//! - A row with a missing or non-numeric coordinate is dropped with a warning on its
//!   track (which usually leaves a gap, see above).
//! - A file from which no track can be built is an error naming the file.

use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod xml;
pub use xml::parse_trackmate_xml;

/// How to interpret units the file does not state (or states as pixels / frames).
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Millimetres per pixel; needed when positions are in pixels.
    pub pixel_size: Option<f64>,
    /// Seconds per frame; needed when times are in frames, otherwise it overrides the
    /// interval inferred from the time column.
    pub frame_interval: Option<f64>,
}

impl ReadOptions {
    /// Refuse a unit that cannot scale anything (zero, negative or not a number), so
    /// that no track is read in a unit that silently makes every speed infinite.
    pub fn validate(&self) -> Result<()> {
        for (flag, field, v) in [
            ("--pixel-size", "pixel_size", self.pixel_size),
            ("--frame-interval", "frame_interval", self.frame_interval),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(Error::Invalid(format!(
                        "{flag} ({field}) {v}: must be positive"
                    )));
                }
            }
        }
        Ok(())
    }
}

/// A run of consecutive frames of one track, positions in mm.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Frame number of the first position.
    pub start_frame: i64,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

impl Segment {
    pub(crate) fn len(&self) -> usize {
        self.x.len()
    }
    pub(crate) fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// One worm-head track, split into contiguous segments.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub id: i64,
    /// Spots read for this track (including any later found unusable).
    pub n_spots: usize,
    /// Time from the first to the last spot, s.
    pub duration: f64,
    pub segments: Vec<Segment>,
    /// Problems found while reading, in words a user can act on.
    pub warnings: Vec<String>,
    /// False when the track cannot be fitted at all (duplicate frames, ...).
    pub usable: bool,
}

/// All tracks of one file on a common frame grid.
#[derive(Debug, Clone)]
pub struct TrackSet {
    pub source: PathBuf,
    /// Frame interval, s.
    pub dt: f64,
    /// True when `dt` was inferred from the time column rather than given.
    pub dt_inferred: bool,
    pub tracks: Vec<Track>,
    /// File-level remarks (units assumed, rows without a track, ...).
    pub warnings: Vec<String>,
}

impl TrackSet {
    pub fn n_spots(&self) -> usize {
        self.tracks.iter().map(|t| t.n_spots).sum()
    }
}

/// Read tracks from `path`: XML (a `.xml` name, or contents starting with `<`) as a
/// TrackMate session or track export, anything else as CSV (TrackMate spots or plain
/// `track,t,x,y`, told apart by the header).
pub fn read_tracks(path: &Path, opts: &ReadOptions) -> Result<TrackSet> {
    use std::io::BufRead;
    let io = |e| Error::io(path, e);
    let ext_xml = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("xml"));
    // XML is streamed (a session runs to a gigabyte); CSV is read whole and parsed in
    // parallel chunks.
    stage("read_tracks start");
    let file = std::fs::File::open(path).map_err(io)?;
    std::thread::scope(|s| {
        let mut src = ReadAhead::start(s, file);
        let head = src.fill_buf().map_err(io)?;
        let starts_with_markup = head
            .strip_prefix(b"\xef\xbb\xbf".as_slice())
            .unwrap_or(head)
            .iter()
            .find(|c| !c.is_ascii_whitespace())
            == Some(&b'<');
        if ext_xml || starts_with_markup {
            xml::read_trackmate_xml(src, path, opts)
        } else {
            drop(src);
            let b = read_file(path)?;
            stage("csv read_file");
            let r = parse_tracks_csv(&b, path, opts);
            stage("csv after parse");
            drop(b);
            stage("csv drop bytes");
            r
        }
    })
}

/// A file read ahead on a second thread in 1 MiB pieces, so that the kernel's copy of
/// the next piece overlaps the parse of this one. Dropping it stops the thread.
struct ReadAhead {
    rx: std::sync::mpsc::Receiver<std::io::Result<Vec<u8>>>,
    spare: std::sync::mpsc::Sender<Vec<u8>>,
    cur: Vec<u8>,
    pos: usize,
    end: bool,
}

impl ReadAhead {
    const PIECE: u64 = 1 << 20;

    fn start<'s>(s: &'s std::thread::Scope<'s, '_>, mut file: std::fs::File) -> Self {
        use std::io::Read;
        let (tx, rx) = std::sync::mpsc::sync_channel(4);
        let (spare, spares) = std::sync::mpsc::channel::<Vec<u8>>();
        s.spawn(move || loop {
            let mut b = spares
                .try_recv()
                .unwrap_or_else(|_| Vec::with_capacity(Self::PIECE as usize));
            b.clear();
            let r = (&mut file).take(Self::PIECE).read_to_end(&mut b);
            let last = !matches!(r, Ok(n) if n > 0);
            // A closed channel: the reader has stopped.
            if tx.send(r.map(|_| b)).is_err() || last {
                return;
            }
        });
        ReadAhead {
            rx,
            spare,
            cur: Vec::new(),
            pos: 0,
            end: false,
        }
    }
}

impl std::io::Read for ReadAhead {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        use std::io::BufRead;
        let n = self.fill_buf()?.read(out)?;
        self.consume(n);
        Ok(n)
    }
}

impl std::io::BufRead for ReadAhead {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        while self.pos == self.cur.len() && !self.end {
            match self.rx.recv() {
                Ok(Ok(b)) if !b.is_empty() => {
                    let old = std::mem::replace(&mut self.cur, b);
                    let _ = self.spare.send(old);
                    self.pos = 0;
                }
                Ok(Err(e)) => {
                    self.end = true;
                    return Err(e);
                }
                _ => self.end = true,
            }
        }
        Ok(&self.cur[self.pos..])
    }
    fn consume(&mut self, n: usize) {
        self.pos = (self.pos + n).min(self.cur.len());
    }
}

/// The whole file, read in two halves at once when it is large: a session XML of a
/// million spots is most of a gigabyte, and the kernel's copy into fresh memory
/// (page faults included) took a quarter of the reading time on one core.
fn read_file(path: &Path) -> Result<Vec<u8>> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileExt;
        let io = |e| Error::io(path, e);
        let file = std::fs::File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        if (32 << 20..1 << 40).contains(&len) {
            let mut buf = vec![0u8; len as usize];
            let half = len / 2;
            let (a, b) = buf.split_at_mut(half as usize);
            let (ra, rb) = std::thread::scope(|s| {
                let h = s.spawn(|| file.read_exact_at(b, half));
                (file.read_exact_at(a, 0), h.join())
            });
            // A file that changed length while read is read again the plain way.
            let mut probe = [0u8; 1];
            if ra.is_ok()
                && matches!(rb, Ok(Ok(())))
                && matches!(file.read_at(&mut probe, len), Ok(0))
            {
                return Ok(buf);
            }
        }
    }
    crate::io::read_bytes(path)
}

/// One spot as read, before the track is assembled.
#[derive(Debug, Clone, Copy)]
struct RawSpot {
    frame: Option<i64>,
    t: Option<f64>,
    x: f64,
    y: f64,
}

#[derive(Default)]
struct RawTrack {
    spots: Vec<RawSpot>,
    warnings: Vec<String>,
    bad_rows: usize,
}

/// Millimetres per length unit; `Ok(None)` for an empty unit. `place` names where the
/// unit was read (a CSV units row, an XML attribute) for the error message.
fn length_scale(
    unit: &str,
    pixel_size: Option<f64>,
    path: &Path,
    place: &str,
) -> Result<Option<f64>> {
    let u = unit
        .trim()
        .trim_matches(|c| c == '(' || c == ')')
        .trim()
        .to_ascii_lowercase();
    Ok(Some(match u.as_str() {
        "" => return Ok(None),
        "mm" | "millimeter" | "millimetre" | "millimeters" | "millimetres" => 1.0,
        "micron" | "microns" | "um" | "µm" | "μm" | "micrometer" | "micrometre" => 1e-3,
        "nm" | "nanometer" => 1e-6,
        "cm" => 10.0,
        "m" | "meter" | "metre" => 1e3,
        "pixel" | "pixels" | "px" => match pixel_size {
            Some(p) => p,
            None => {
                return Err(Error::bad_input(
                    path,
                    place,
                    "positions are in pixels",
                    "give the pixel size (--pixel-size MM_PER_PIXEL, or pixel_size= in Python)",
                ))
            }
        },
        other => {
            return Err(Error::bad_input(
                path,
                place,
                format!("unknown length unit '{other}'"),
                "use micron, mm or pixel (with --pixel-size)",
            ))
        }
    }))
}

/// Seconds per time unit: `Ok(None)` for an empty unit, `Ok(Some(None))` for frames
/// (times are then frame numbers).
fn time_scale(unit: &str, path: &Path, place: &str) -> Result<Option<Option<f64>>> {
    let u = unit
        .trim()
        .trim_matches(|c| c == '(' || c == ')')
        .trim()
        .to_ascii_lowercase();
    Ok(Some(match u.as_str() {
        "" => return Ok(None),
        "s" | "sec" | "secs" | "second" | "seconds" => Some(1.0),
        "ms" | "msec" | "millisecond" | "milliseconds" => Some(1e-3),
        "min" | "minute" | "minutes" => Some(60.0),
        "frame" | "frames" => None,
        other => {
            return Err(Error::bad_input(
                path,
                place,
                format!("unknown time unit '{other}'"),
                "use sec, ms or frame (with --frame-interval)",
            ))
        }
    }))
}

fn parse_num(field: &[u8]) -> Option<f64> {
    let s = std::str::from_utf8(field).ok()?.trim();
    let v: f64 = s.parse().ok()?;
    v.is_finite().then_some(v)
}

/// A number in a field, accepting a decimal comma (`2,5`) when the columns are not
/// comma-separated: spreadsheets set to a European locale save semicolon-separated
/// files with decimal commas.
fn parse_field(field: &[u8], decimal_comma: bool) -> Option<f64> {
    parse_num(field).or_else(|| {
        if !decimal_comma || !field.contains(&b',') {
            return None;
        }
        let f: Vec<u8> = field
            .iter()
            .map(|&c| if c == b',' { b'.' } else { c })
            .collect();
        parse_num(&f)
    })
}

/// The column separator, from the header line: the most frequent of comma, semicolon
/// and tab (comma on a tie or when none occurs).
fn sniff_delimiter(bytes: &[u8]) -> u8 {
    let first = bytes.split(|&c| c == b'\n').next().unwrap_or_default();
    let n = |d: u8| first.iter().filter(|&&c| c == d).count();
    let (comma, semi, tab) = (n(b','), n(b';'), n(b'\t'));
    if comma >= semi && comma >= tab {
        b','
    } else if semi >= tab {
        b';'
    } else {
        b'\t'
    }
}

fn delimiter_name(d: u8) -> &'static str {
    match d {
        b';' => "semicolon",
        b'\t' => "tab",
        _ => "comma",
    }
}

/// The reader past the header, the header's names and the separator ([`open_csv`]).
type OpenedCsv<'a> = (csv::Reader<&'a [u8]>, Vec<String>, u8);

/// A spots CSV opened at its first line: the reader (past the header), the header's
/// names (trimmed, byte-order mark removed, case kept) and the separator sniffed from
/// it. The spots parser and the `--group-by` column reader open a file alike, so a
/// file one of them reads the other reads the same way.
fn open_csv<'a>(bytes: &'a [u8], path: &Path) -> Result<OpenedCsv<'a>> {
    let delim = sniff_delimiter(bytes);
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .delimiter(delim)
        .from_reader(bytes);
    let mut rec = csv::ByteRecord::new();
    if !rdr
        .read_byte_record(&mut rec)
        .map_err(|e| csv_error(path, delim, 1, e))?
    {
        return Err(Error::bad_input(
            path,
            "line 1",
            "the file is empty",
            "export the spots table again",
        ));
    }
    let header = rec
        .iter()
        .map(|f| {
            String::from_utf8_lossy(f)
                .trim()
                .trim_start_matches('\u{feff}')
                .to_string()
        })
        .collect();
    Ok((rdr, header, delim))
}

/// A CSV reader's error at its line in the file, for a reader started at
/// `first_line` (1 for the whole file, later for a chunk).
fn csv_error(path: &Path, delim: u8, first_line: usize, e: csv::Error) -> Error {
    let line = first_line + e.position().map(|p| p.line() as usize).unwrap_or(1) - 1;
    Error::bad_input(
        path,
        format!("line {line}"),
        format!("unreadable CSV ({}-separated): {e}", delimiter_name(delim)),
        "check the file is a comma-, semicolon- or tab-separated export",
    )
}

/// The column names (lower case) a spots CSV is read by, in the order track, x, y,
/// time, frame: TrackMate's (recognised by `TRACK_ID`) and the plain layout's.
const TRACKMATE_COLUMNS: [&[&str]; 5] = [
    &["track_id"],
    &["position_x"],
    &["position_y"],
    &["position_t"],
    &["frame"],
];
const PLAIN_COLUMNS: [&[&str]; 5] = [
    &["track", "track_id", "id"],
    &["x"],
    &["y"],
    &["t", "time"],
    &["frame"],
];

/// Whether the spots-CSV parser reads a column of this name (any case), so that a
/// table built elsewhere (a pandas DataFrame) can leave out the columns it ignores.
pub fn is_read_column(name: &str) -> bool {
    let name = name.to_ascii_lowercase();
    TRACKMATE_COLUMNS
        .iter()
        .chain(PLAIN_COLUMNS.iter())
        .any(|names| names.contains(&name.as_str()))
}

/// Parse a CSV of spots. TrackMate exports are recognised by a `TRACK_ID` column;
/// otherwise the columns `track`, `t`, `x`, `y` (optionally `frame`) are required.
pub fn parse_tracks_csv(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<TrackSet> {
    let (mut rdr, header, delim) = open_csv(bytes, path)?;
    let header: Vec<String> = header.iter().map(|h| h.to_ascii_lowercase()).collect();
    let mut rec = csv::ByteRecord::new();
    let read_err = |e: csv::Error| csv_error(path, delim, 1, e);
    let decimal_comma = delim != b',';
    let num = |f: &[u8]| parse_field(f, decimal_comma);
    let col = |names: &[&str]| {
        names
            .iter()
            .find_map(|n| header.iter().position(|h| h == n))
    };
    let trackmate = col(&["track_id"]).is_some();
    let [track, x, y, t, frame] = if trackmate {
        TRACKMATE_COLUMNS
    } else {
        PLAIN_COLUMNS
    };
    let (c_track, c_x, c_y, c_t, c_frame) = (col(track), col(x), col(y), col(t), col(frame));
    let need = |c: Option<usize>, name: &str| {
        c.ok_or_else(|| {
            // One column holding separators of another kind: say so, rather than
            // only that a column is missing.
            let one = match header.as_slice() {
                [h] if h.contains(' ') || h.contains('|') || h.contains(':') => format!(
                    " (the header is one {}-separated column '{h}')",
                    delimiter_name(delim)
                ),
                _ => String::new(),
            };
            Error::bad_input(
                path,
                "header (line 1)",
                format!("no column '{name}'{one}"),
                if trackmate {
                    "export the TrackMate spots table with TRACK_ID, POSITION_X, POSITION_Y and POSITION_T or FRAME"
                } else {
                    "give a header 'track,t,x,y' (or a TrackMate spots export with TRACK_ID)"
                },
            )
        })
    };
    let c_track = need(c_track, if trackmate { "TRACK_ID" } else { "track" })?;
    let c_x = need(c_x, if trackmate { "POSITION_X" } else { "x" })?;
    let c_y = need(c_y, if trackmate { "POSITION_Y" } else { "y" })?;
    if c_t.is_none() && c_frame.is_none() {
        return Err(need(None, if trackmate { "POSITION_T" } else { "t" }).unwrap_err());
    }

    let mut warnings = Vec::new();
    // Units: TrackMate 7 writes three more header rows; the last holds "(micron)",
    // "(sec)" ... Header rows are recognised by a non-numeric X field.
    let mut len_unit: Option<String> = None;
    let mut time_unit: Option<String> = None;
    let mut first_data: Option<csv::ByteRecord> = None;
    let mut line = 1usize;
    for _ in 0..3 {
        if !rdr.read_byte_record(&mut rec).map_err(read_err)? {
            break;
        }
        line += 1;
        if rec.get(c_x).and_then(num).is_some() || rec.get(c_track).and_then(num).is_some() {
            first_data = Some(rec.clone());
            break;
        }
        let get = |c: usize| String::from_utf8_lossy(rec.get(c).unwrap_or_default()).into_owned();
        let xu = get(c_x);
        if xu.trim().starts_with('(') || line == 4 {
            len_unit = Some(xu);
            if let Some(ct) = c_t {
                time_unit = Some(get(ct));
            }
        }
    }
    // Length scale to mm.
    let lscale = match &len_unit {
        Some(u) => length_scale(u, opts.pixel_size, path, "units row")?,
        None => None,
    };
    let lscale = match (lscale, opts.pixel_size) {
        (Some(s), Some(_)) if len_unit.as_deref().is_some_and(|u| !u.contains("pix")) => {
            warnings.push(format!(
                "--pixel-size ignored: the file states positions in {}",
                len_unit.as_deref().unwrap_or("").trim()
            ));
            s
        }
        (Some(s), _) => s,
        (None, Some(p)) => p,
        (None, None) => {
            warnings.push("no length unit in the file: positions taken as mm (give --pixel-size, or pixel_size= in Python, if they are pixels)".into());
            1.0
        }
    };
    // Time scale to s; None means the time column counts frames.
    // An empty unit cell, "( )", says no more than a missing units row, so both warn.
    let stated = match &time_unit {
        Some(u) => time_scale(u, path, "units row")?,
        None => None,
    };
    let tscale: Option<f64> = stated.unwrap_or(Some(1.0));
    if stated.is_none() && c_t.is_some() {
        warnings.push("no time unit in the file: times taken as seconds".into());
    }
    let t_in_frames = tscale.is_none();
    if t_in_frames && opts.frame_interval.is_none() {
        return Err(Error::bad_input(
            path,
            "units row",
            "times are in frames",
            "give the frame interval (--frame-interval SECONDS, or frame_interval= in Python)",
        ));
    }

    // Data rows: split at line boundaries into chunks parsed in parallel (TrackMate
    // never quotes a line break inside a field), merged in file order.
    let (start, line0) = match &first_data {
        Some(r) => (r.position().map(|p| p.byte() as usize).unwrap_or(0), line),
        None => (rdr.position().byte() as usize, line + 1),
    };
    let cols = Cols {
        track: c_track,
        x: c_x,
        y: c_y,
        t: c_t,
        frame: c_frame,
        t_scale: if t_in_frames {
            1.0
        } else {
            tscale.unwrap_or(1.0)
        },
        l_scale: lscale,
        delimiter: delim,
        decimal_comma,
    };
    let data = &bytes[start.min(bytes.len())..];
    let mut bounds = vec![0usize];
    const CHUNK: usize = 1 << 20;
    while *bounds.last().unwrap_or(&0) < data.len() {
        let b = *bounds.last().unwrap_or(&0);
        let mut e = (b + CHUNK).min(data.len());
        while e < data.len() && data[e - 1] != b'\n' {
            e += 1;
        }
        bounds.push(e);
    }
    stage("csv header");
    let chunks: Vec<(usize, usize)> = bounds.windows(2).map(|w| (w[0], w[1])).collect();
    let mut first_lines = Vec::with_capacity(chunks.len());
    let mut l = line0;
    for &(a, b) in &chunks {
        first_lines.push(l);
        l += data[a..b].iter().filter(|&&c| c == b'\n').count();
    }
    use rayon::prelude::*;
    let parts: Vec<Result<ChunkOut>> = chunks
        .par_iter()
        .zip(first_lines.par_iter())
        .map(|(&(a, b), &fl)| parse_chunk(&data[a..b], fl, &cols, path))
        .collect();
    let mut raw: BTreeMap<i64, RawTrack> = BTreeMap::new();
    let (mut no_track, mut bad_untracked) = (0usize, 0usize);
    for part in parts {
        let part = part?;
        no_track += part.no_track;
        bad_untracked += part.bad_untracked;
        for (id, rt) in part.raw {
            let e = raw.entry(id).or_default();
            e.spots.extend(rt.spots);
            for w in rt.warnings {
                if e.warnings.len() < 3 {
                    e.warnings.push(w);
                }
            }
            e.bad_rows += rt.bad_rows;
        }
    }
    if no_track > 0 {
        warnings.push(format!("{no_track} spots without a track ignored"));
    }
    if bad_untracked > 0 {
        warnings.push(format!(
            "{bad_untracked} rows with an unreadable track id ignored"
        ));
    }
    // Times in frames become frame numbers.
    if t_in_frames {
        for rt in raw.values_mut() {
            for s in &mut rt.spots {
                if s.frame.is_none() {
                    s.frame = s.t.map(|t| t.round() as i64);
                }
                s.t = None;
            }
        }
    }
    assemble(raw, path, opts.frame_interval, warnings)
}

/// Column positions and unit scales of a spot table.
struct Cols {
    track: usize,
    x: usize,
    y: usize,
    t: Option<usize>,
    frame: Option<usize>,
    t_scale: f64,
    l_scale: f64,
    delimiter: u8,
    decimal_comma: bool,
}

#[derive(Default)]
struct ChunkOut {
    raw: BTreeMap<i64, RawTrack>,
    no_track: usize,
    bad_untracked: usize,
}

/// Parse the data rows in `bytes`, whose first row is on line `first_line`.
fn parse_chunk(bytes: &[u8], first_line: usize, c: &Cols, path: &Path) -> Result<ChunkOut> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .delimiter(c.delimiter)
        .from_reader(bytes);
    let mut rec = csv::ByteRecord::new();
    let mut out = ChunkOut::default();
    let num = |f: &[u8]| parse_field(f, c.decimal_comma);
    let mut line = first_line;
    loop {
        match rdr.read_byte_record(&mut rec) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(csv_error(path, c.delimiter, first_line, e)),
        }
        let this_line = line;
        line += 1;
        let tid_s = std::str::from_utf8(rec.get(c.track).unwrap_or_default())
            .unwrap_or("")
            .trim();
        if tid_s.is_empty()
            || tid_s.eq_ignore_ascii_case("none")
            || tid_s.eq_ignore_ascii_case("nan")
        {
            out.no_track += 1;
            continue;
        }
        let tid: i64 = match tid_s.parse::<i64>() {
            Ok(v) => v,
            Err(_) => match tid_s.parse::<f64>() {
                Ok(v) if v.fract() == 0.0 && v.is_finite() => v as i64,
                _ => {
                    out.bad_untracked += 1;
                    continue;
                }
            },
        };
        let entry = out.raw.entry(tid).or_default();
        let x = rec.get(c.x).and_then(num);
        let y = rec.get(c.y).and_then(num);
        let t = c.t.and_then(|i| rec.get(i)).and_then(num);
        let frame = c.frame.and_then(|i| rec.get(i)).and_then(num);
        let frame_ok = c.frame.is_none() || frame.is_some_and(|f| f.fract() == 0.0);
        let t_ok = c.t.is_none() || t.is_some() || frame.is_some();
        match (x, y) {
            (Some(x), Some(y)) if frame_ok && t_ok => entry.spots.push(RawSpot {
                frame: frame.map(|f| f as i64),
                t: t.map(|t| t * c.t_scale),
                x: x * c.l_scale,
                y: y * c.l_scale,
            }),
            _ => {
                entry.bad_rows += 1;
                if entry.bad_rows <= 3 {
                    entry.warnings.push(format!(
                        "line {this_line}: missing or non-numeric position/time, row dropped"
                    ));
                }
            }
        }
    }
    Ok(out)
}

/// Turn raw spots into tracks on one frame grid: infer dt, sort, check, split at gaps.
fn assemble(
    mut raw: BTreeMap<i64, RawTrack>,
    path: &Path,
    frame_interval: Option<f64>,
    warnings: Vec<String>,
) -> Result<TrackSet> {
    if raw.is_empty() {
        return Err(Error::bad_input(
            path,
            "data rows",
            "no spot belongs to a track",
            "export spots of tracked objects (TRACK_ID filled) or give track,t,x,y rows",
        ));
    }
    stage("before assemble");
    for rt in raw.values_mut() {
        rt.spots.sort_by(|a, b| {
            let ka = (a.frame, a.t.unwrap_or(0.0));
            let kb = (b.frame, b.t.unwrap_or(0.0));
            ka.partial_cmp(&kb).unwrap_or(std::cmp::Ordering::Equal)
        });
    }
    // Frame interval: given, or inferred robustly so that a few bad tracks cannot set
    // it for all: each track votes with its median step (per frame between
    // consecutive spots when frames are known, else its median positive time step,
    // which gaps and a minority of stray rows do not move), and the median vote wins.
    stage("assemble: sort spots");
    let dt = match frame_interval {
        Some(d) => d,
        None => {
            // A vote, not an estimate: the lower middle value, so the interval is one a
            // track actually showed (crate::numbers::median would average 1 s and 3 s).
            let median = |v: &mut Vec<f64>| {
                v.sort_by(|a, b| a.total_cmp(b));
                v[(v.len() - 1) / 2]
            };
            let mut votes: Vec<f64> = Vec::new();
            let mut steps: Vec<f64> = Vec::new();
            for rt in raw.values() {
                let s = &rt.spots;
                steps.clear();
                if s.iter().all(|p| p.frame.is_some() && p.t.is_some()) {
                    // Spots are sorted by frame here.
                    for w in s.windows(2) {
                        let df = (w[1].frame.unwrap_or(0) - w[0].frame.unwrap_or(0)) as f64;
                        if df > 0.0 {
                            steps.push((w[1].t.unwrap_or(0.0) - w[0].t.unwrap_or(0.0)) / df);
                        }
                    }
                } else {
                    let mut ts: Vec<f64> = s.iter().filter_map(|p| p.t).collect();
                    ts.sort_by(|a, b| a.total_cmp(b));
                    steps.extend(ts.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0));
                }
                if !steps.is_empty() {
                    votes.push(median(&mut steps));
                }
            }
            if votes.is_empty() {
                return Err(Error::bad_input(
                    path,
                    "time column",
                    "cannot infer the frame interval (no track has two distinct times)",
                    "give the frame interval (--frame-interval SECONDS, or frame_interval= in Python)",
                ));
            }
            let n_votes = votes.len();
            let backwards = votes.iter().filter(|&&v| v < 0.0).count();
            let dt = median(&mut votes);
            if dt <= 0.0 && backwards > 0 {
                // Passing --frame-interval would not help: every track would then be
                // refused for time running backwards.
                return Err(Error::bad_input(
                    path,
                    "time and frame columns",
                    format!(
                        "time decreases as the frame number increases in {backwards} of {n_votes} tracks (median step {dt:.6} s a frame)"
                    ),
                    "re-export the spots table so that time (POSITION_T) increases with FRAME",
                ));
            }
            dt
        }
    };
    if !(dt.is_finite() && dt > 0.0) {
        return Err(Error::bad_input(
            path,
            "time column",
            format!("frame interval {dt} is not positive"),
            "give the frame interval (--frame-interval SECONDS, or frame_interval= in Python)",
        ));
    }
    stage("assemble: dt");
    let mut tracks = Vec::with_capacity(raw.len());
    for (id, rt) in raw {
        let mut w = rt.warnings;
        if rt.bad_rows > 3 {
            w.push(format!("{} rows dropped in total", rt.bad_rows));
        }
        let n_spots = rt.spots.len();
        let mut usable = n_spots > 0;
        if n_spots == 0 {
            w.push("no usable spot".into());
        }
        // Frame numbers: given, or time on the dt grid (must sit on it).
        let mut frames = Vec::with_capacity(n_spots);
        let t0 = rt.spots.iter().find_map(|s| s.t).unwrap_or(0.0);
        let mut off_grid = 0usize;
        for s in &rt.spots {
            let f = match (s.frame, s.t) {
                (Some(f), _) => f,
                (None, Some(t)) => {
                    let q = t / dt;
                    if (q - q.round()).abs() > 0.1 {
                        off_grid += 1;
                    }
                    q.round() as i64
                }
                (None, None) => unreachable_frame(),
            };
            frames.push(f);
        }
        let _ = t0;
        if off_grid > 0 {
            w.push(format!(
                "{off_grid} spots off the frame grid (dt = {dt} s): irregular sampling, track not fitted"
            ));
            usable = false;
        }
        // Re-sort by frame (times may have been the only key).
        let mut idx: Vec<usize> = (0..n_spots).collect();
        idx.sort_by_key(|&i| frames[i]);
        let mut dups = Vec::new();
        for k in 1..idx.len() {
            if frames[idx[k]] == frames[idx[k - 1]] {
                dups.push(frames[idx[k]]);
            }
        }
        if !dups.is_empty() {
            dups.dedup();
            let shown: Vec<String> = dups.iter().take(5).map(|f| f.to_string()).collect();
            w.push(format!(
                "duplicate frames ({}{}): two spots on one frame, track not fitted (fix the tracking or split the track)",
                shown.join(", "),
                if dups.len() > 5 { ", ..." } else { "" }
            ));
            usable = false;
        }
        // Time must increase with frame when both are given.
        let mut backwards = 0usize;
        for k in 1..idx.len() {
            let (a, b) = (rt.spots[idx[k - 1]], rt.spots[idx[k]]);
            if let (Some(ta), Some(tb)) = (a.t, b.t) {
                if a.frame.is_some() && tb < ta {
                    backwards += 1;
                }
            }
        }
        if backwards > 0 {
            w.push(format!(
                "time goes backwards {backwards} times while the frame number increases: track not fitted"
            ));
            usable = false;
        }
        let mut segments = Vec::new();
        let mut gaps = 0usize;
        let mut missing = 0i64;
        if usable {
            let mut cur: Option<Segment> = None;
            let mut last = i64::MIN;
            for &i in &idx {
                let f = frames[i];
                let s = rt.spots[i];
                match cur.as_mut() {
                    Some(seg) if f == last + 1 => {
                        seg.x.push(s.x);
                        seg.y.push(s.y);
                    }
                    _ => {
                        if let Some(seg) = cur.take() {
                            gaps += 1;
                            missing += f - last - 1;
                            segments.push(seg);
                        }
                        cur = Some(Segment {
                            start_frame: f,
                            x: vec![s.x],
                            y: vec![s.y],
                        });
                    }
                }
                last = f;
            }
            segments.extend(cur);
            if gaps > 0 {
                w.push(format!(
                    "{gaps} gaps ({missing} missing frames): fitted as {} separate segments",
                    segments.len()
                ));
            }
        }
        let duration = if idx.len() >= 2 {
            (frames[idx[idx.len() - 1]] - frames[idx[0]]) as f64 * dt
        } else {
            0.0
        };
        tracks.push(Track {
            id,
            n_spots,
            duration,
            segments,
            warnings: w,
            usable,
        });
    }
    stage("assemble: segments (incl. raw drop)");
    Ok(TrackSet {
        source: path.to_path_buf(),
        dt,
        dt_inferred: frame_interval.is_none(),
        tracks,
        warnings,
    })
}

/// With `TANGLEKIT_READ_STAGES` set, the time since the previous stage of this
/// thread's read, on stderr: where a read of a large file spends its time (issue 10
/// item 2, BENCHMARKS.md) is found by running it, not by reading the profile.
pub(crate) fn stage(name: &str) {
    thread_local!(static LAST: std::cell::Cell<Option<std::time::Instant>> = const { std::cell::Cell::new(None) });
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    if !*ON.get_or_init(|| std::env::var_os("TANGLEKIT_READ_STAGES").is_some()) {
        return;
    }
    let now = std::time::Instant::now();
    LAST.with(|last| {
        if let Some(before) = last.get() {
            eprintln!("stage {name}: {:.4} s", (now - before).as_secs_f64());
        }
        last.set(Some(now));
    });
}

fn unreachable_frame() -> i64 {
    // The parser only keeps spots with a frame or a time; see `handle` in parse_tracks_csv.
    0
}

/// The value of column `column` for each track of the CSV track file `path`, for
/// pooled fits (`fit-gait --group-by COLUMN`): an experiment, a worm, a condition. The
/// column is found by name (case-insensitive) like the others; rows whose track id is
/// not a number (TrackMate's extra header rows, spots without a track) are skipped.
/// A track with two different values is an error naming both lines, since it cannot be
/// pooled into two groups; a track whose value is empty belongs to no group.
pub fn read_group_column(path: &Path, column: &str) -> Result<BTreeMap<i64, String>> {
    let bytes = crate::io::read_bytes(path)?;
    let first = bytes
        .strip_prefix(b"\xef\xbb\xbf".as_slice())
        .unwrap_or(&bytes)
        .iter()
        .find(|c| !c.is_ascii_whitespace());
    if first == Some(&b'<') {
        return Err(Error::bad_input(
            path,
            "--group-by",
            format!("'{column}' names a CSV column, and this is an XML file"),
            "give several XML files with --group-by file (one group a file), or export the spots as CSV with the column",
        ));
    }
    let (mut rdr, header, delim) = open_csv(&bytes, path)?;
    let mut rec = csv::ByteRecord::new();
    let unreadable = |e: csv::Error| csv_error(path, delim, 1, e);
    let find = |n: &str| header.iter().position(|h| h.eq_ignore_ascii_case(n));
    let c_group = find(column).ok_or_else(|| {
        Error::bad_input(
            path,
            "header (line 1)",
            format!(
                "no column '{column}' to group by (columns: {})",
                header.join(", ")
            ),
            "name one of the file's columns with --group-by, or give several files with --group-by file",
        )
    })?;
    let c_track = ["track_id", "track", "id"]
        .iter()
        .find_map(|n| find(n))
        .ok_or_else(|| {
            Error::bad_input(
                path,
                "header (line 1)",
                "no track column (TRACK_ID or track)",
                "give a TrackMate spots export or a 'track,t,x,y' file",
            )
        })?;
    let mut out: BTreeMap<i64, (String, usize)> = BTreeMap::new();
    let mut line = 1usize;
    while rdr.read_byte_record(&mut rec).map_err(unreadable)? {
        line += 1;
        let Some(id) = rec.get(c_track).and_then(parse_num) else {
            continue;
        };
        if id.fract() != 0.0 {
            continue;
        }
        let id = id as i64;
        let v = String::from_utf8_lossy(rec.get(c_group).unwrap_or_default())
            .trim()
            .to_string();
        match out.get(&id) {
            Some((prev, at)) if *prev != v => {
                return Err(Error::bad_input(
                    path,
                    format!("line {line}"),
                    format!(
                        "track {id} has {column} = '{v}' here and '{prev}' on line {at}: a track belongs to one group"
                    ),
                    format!("correct the {column} column, or group by another column"),
                ))
            }
            Some(_) => {}
            None => {
                out.insert(id, (v, line));
            }
        }
    }
    Ok(out
        .into_iter()
        .filter(|(_, (v, _))| !v.is_empty())
        .map(|(k, (v, _))| (k, v))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> PathBuf {
        PathBuf::from("test.csv")
    }

    #[test]
    fn trackmate7_four_header_rows_with_units() {
        let csv = "LABEL,ID,TRACK_ID,QUALITY,POSITION_X,POSITION_Y,POSITION_Z,POSITION_T,FRAME\n\
Label,Spot ID,Track ID,Quality,X,Y,Z,T,Frame\n\
Label,Spot ID,Track ID,Quality,X,Y,Z,T,Frame\n\
,,,(quality),(micron),(micron),(micron),(sec),\n\
ID2,2,0,1,2000,0,0,0.5,2\n\
ID0,0,0,1,0,0,0,0.0,0\n\
ID1,1,0,1,1000,500,0,0.25,1\n\
ID3,3,,1,5,5,0,0.25,1\n";
        let ts = parse_tracks_csv(csv.as_bytes(), &p(), &ReadOptions::default()).unwrap();
        assert!((ts.dt - 0.25).abs() < 1e-12);
        assert_eq!(ts.tracks.len(), 1);
        let t = &ts.tracks[0];
        assert_eq!(t.n_spots, 3);
        assert_eq!(t.segments.len(), 1);
        // microns -> mm, rows sorted by frame
        assert_eq!(t.segments[0].x, vec![0.0, 1.0, 2.0]);
        assert_eq!(t.segments[0].y, vec![0.0, 0.5, 0.0]);
        assert!((t.duration - 0.5).abs() < 1e-12);
        assert!(ts
            .warnings
            .iter()
            .any(|w| w.contains("1 spots without a track")));
    }

    #[test]
    fn single_header_pixels_and_frames_need_options() {
        let csv = "TRACK_ID,POSITION_X,POSITION_Y,FRAME\n3,10,0,0\n3,20,0,1\n3,30,0,2\n";
        let opts = ReadOptions {
            pixel_size: Some(0.05),
            frame_interval: Some(1.0 / 30.0),
        };
        let ts = parse_tracks_csv(csv.as_bytes(), &p(), &opts).unwrap();
        let seg = &ts.tracks[0].segments[0];
        assert!((seg.x[2] - 1.5).abs() < 1e-12);
        assert!((ts.dt - 1.0 / 30.0).abs() < 1e-15);
        // Pixel units in the units row without --pixel-size is an error naming the fix.
        let csv4 = "TRACK_ID,POSITION_X,POSITION_Y,POSITION_T,FRAME\nTrack ID,X,Y,T,Frame\nTrack ID,X,Y,T,Frame\n,(pixel),(pixel),(frame),\n0,1,1,0,0\n";
        let err = parse_tracks_csv(csv4.as_bytes(), &p(), &ReadOptions::default()).unwrap_err();
        assert!(err.to_string().contains("--pixel-size"), "{err}");
        let err = parse_tracks_csv(
            csv4.as_bytes(),
            &p(),
            &ReadOptions {
                pixel_size: Some(0.1),
                frame_interval: None,
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("--frame-interval"), "{err}");
    }

    #[test]
    fn duplicate_frames_spoil_only_their_track_and_gaps_split() {
        let csv = "track,t,x,y\n1,0.0,0,0\n1,0.1,1,0\n1,0.1,1.1,0\n1,0.2,2,0\n\
2,0.0,0,0\n2,0.1,0,1\n2,0.4,0,4\n2,0.5,0,5\n2,0.3,0,3\n";
        let ts = parse_tracks_csv(csv.as_bytes(), &p(), &ReadOptions::default()).unwrap();
        assert!((ts.dt - 0.1).abs() < 1e-12);
        let t1 = &ts.tracks[0];
        assert!(!t1.usable);
        assert!(
            t1.warnings
                .iter()
                .any(|w| w.contains("duplicate frames (1)")),
            "{:?}",
            t1.warnings
        );
        let t2 = &ts.tracks[1];
        assert!(t2.usable);
        assert_eq!(t2.segments.len(), 2);
        assert_eq!(t2.segments[0].y, vec![0.0, 1.0]);
        assert_eq!(t2.segments[1].start_frame, 3);
        assert_eq!(t2.segments[1].y, vec![3.0, 4.0, 5.0]);
        assert!(t2
            .warnings
            .iter()
            .any(|w| w.contains("1 gaps (1 missing frames)")));
    }

    #[test]
    fn read_columns_are_those_the_parser_looks_up() {
        for c in [
            "TRACK_ID",
            "POSITION_X",
            "position_y",
            "POSITION_T",
            "FRAME",
            "track",
            "x",
            "Time",
        ] {
            assert!(is_read_column(c), "{c}");
        }
        for c in ["LABEL", "QUALITY", "POSITION_Z", "condition"] {
            assert!(!is_read_column(c), "{c}");
        }
    }

    #[test]
    fn bad_rows_are_dropped_with_a_warning_on_their_track() {
        let csv = "track,t,x,y\n5,0,0,0\n5,1,abc,0\n5,2,2,NaN\n5,3,3,0\n7,0,0,0\n7,1,1,1\n";
        let ts = parse_tracks_csv(csv.as_bytes(), &p(), &ReadOptions::default()).unwrap();
        let t5 = ts.tracks.iter().find(|t| t.id == 5).unwrap();
        assert_eq!(t5.n_spots, 2);
        assert_eq!(
            t5.warnings
                .iter()
                .filter(|w| w.contains("row dropped"))
                .count(),
            2
        );
        assert!(t5.warnings.iter().any(|w| w.contains("line 3")));
        let t7 = ts.tracks.iter().find(|t| t.id == 7).unwrap();
        assert!(t7.warnings.is_empty(), "{:?}", t7.warnings);
    }

    #[test]
    fn nothing_usable_is_an_error_naming_the_file() {
        let err = parse_tracks_csv(b"track,t,x,y\n", &p(), &ReadOptions::default()).unwrap_err();
        assert!(err.to_string().contains("test.csv"), "{err}");
        let err = parse_tracks_csv(b"a,b\n1,2\n", &p(), &ReadOptions::default()).unwrap_err();
        assert!(err.to_string().contains("no column 'track'"), "{err}");
        let err = parse_tracks_csv(b"", &p(), &ReadOptions::default()).unwrap_err();
        assert!(err.to_string().contains("empty"), "{err}");
    }

    #[test]
    fn trackmate_xml() {
        let xml = r#"<?xml version="1.0" encoding="UTF-8"?>
<Tracks nTracks="2" spaceUnits="micron" frameInterval="0.5" timeUnits="sec" generationDateTime="x" from="TrackMate v7">
  <particle nSpots="3">
    <detection t="1" x="1000.0" y="0.0" z="0.0" />
    <detection t="0" x="0.0" y="0.0" z="0.0" />
    <detection t="2" x="2000.0" y="0.0" z="0.0" />
  </particle>
  <particle nSpots="1">
    <detection t="0" x="bad" y="0.0" z="0.0" />
    <detection t="1" x="3.0" y="0.0" z="0.0" />
  </particle>
</Tracks>"#;
        let ts = parse_trackmate_xml(xml, Path::new("t.xml"), &ReadOptions::default()).unwrap();
        assert_eq!(ts.tracks.len(), 2);
        assert!((ts.dt - 0.5).abs() < 1e-12);
        assert_eq!(ts.tracks[0].segments[0].x, vec![0.0, 1.0, 2.0]);
        assert!(
            ts.tracks[1].warnings[0].contains("line 9"),
            "{:?}",
            ts.tracks[1].warnings
        );
    }

    #[test]
    fn time_going_backwards_is_a_track_warning() {
        let csv = "TRACK_ID,POSITION_X,POSITION_Y,POSITION_T,FRAME\n0,0,0,0.0,0\n0,1,0,0.2,1\n0,2,0,0.1,2\n1,0,0,0,0\n1,1,0,0.1,1\n";
        let ts = parse_tracks_csv(
            csv.as_bytes(),
            &p(),
            &ReadOptions {
                pixel_size: None,
                frame_interval: Some(0.1),
            },
        )
        .unwrap();
        assert!(!ts.tracks[0].usable);
        assert!(ts.tracks[0]
            .warnings
            .iter()
            .any(|w| w.contains("backwards")));
        assert!(ts.tracks[1].usable);
    }
}

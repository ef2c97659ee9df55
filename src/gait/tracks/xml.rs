//! TrackMate's two XML layouts, read by one streaming pass (quick-xml) over the bytes:
//!
//! - the session file that `File > Save` writes (`<TrackMate>` / `<Model>` with
//!   `AllSpots`, `AllTracks` as edge lists and `FilteredTracks`; `Settings/ImageData`),
//!   which is the file most users have;
//! - the "Export tracks to XML" layout (`<Tracks>` / `<particle>` / `<detection>`).
//!
//! Session files of a million spots run to hundreds of megabytes, so nothing here may
//! be quadratic: line numbers come from a counter that only moves forward with the
//! parser, spot and edge attributes are read on a second thread while the markup pass
//! goes on, and edges find their spots through a direct ID table (or binary search).
//!
//! The file must be well formed to the end. A session cut short loses tracks silently
//! if the reader stops at the break, so truncation and malformed markup are errors
//! naming the line and the element, never a partial read.

use super::{assemble, length_scale, time_scale, RawSpot, RawTrack, ReadOptions, TrackSet};
use crate::error::{Error, Result};
use quick_xml::events::{attributes::Attribute, BytesStart, Event};
use quick_xml::Reader;
use std::collections::BTreeMap;
use std::path::Path;

const FIX_DAMAGED: &str =
    "the file is damaged or cut short: save it again from TrackMate (File > Save) or copy it again";

/// Line numbers by an incremental count of newlines, so asking for the line of every
/// element of a file costs one pass over it in total.
struct Lines {
    off: usize,
    line: usize,
}

impl Lines {
    fn at(&mut self, bytes: &[u8], off: usize) -> usize {
        let off = off.min(bytes.len());
        let count = |b: &[u8]| memchr::memchr_iter(b'\n', b).count();
        if off >= self.off {
            self.line += count(&bytes[self.off..off]);
        } else {
            self.line -= count(&bytes[off..self.off]);
        }
        self.off = off;
        self.line
    }
}

/// The event stream with the bookkeeping the error messages need.
struct Xml<'a> {
    reader: Reader<&'a [u8]>,
    bytes: &'a [u8],
    path: &'a Path,
    lines: Lines,
    /// Byte offsets of the `<` of every element still open, to name the element a
    /// truncated file ends inside.
    open: Vec<usize>,
}

fn lossy(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

impl<'a> Xml<'a> {
    fn new(bytes: &'a [u8], path: &'a Path) -> Self {
        let mut reader = Reader::from_reader(bytes);
        reader.config_mut().check_end_names = true;
        Xml {
            reader,
            bytes,
            path,
            lines: Lines { off: 0, line: 1 },
            open: Vec::new(),
        }
    }

    fn line(&mut self, off: usize) -> usize {
        self.lines.at(self.bytes, off)
    }

    /// An error at byte `off`; `what` names the element (and attribute).
    fn err(
        &mut self,
        off: usize,
        what: impl std::fmt::Display,
        problem: impl Into<String>,
        fix: impl Into<String>,
    ) -> Error {
        let line = self.line(off);
        Error::bad_input(self.path, format!("line {line}, {what}"), problem, fix)
    }

    /// Name of the element whose `<` is at `off`.
    fn name_at(&self, off: usize) -> String {
        let rest = &self.bytes[(off + 1).min(self.bytes.len())..];
        let end = rest
            .iter()
            .position(|&c| c.is_ascii_whitespace() || c == b'>' || c == b'/')
            .unwrap_or(rest.len());
        lossy(&rest[..end.min(64)])
    }

    /// The next event and the offset of its first byte. End of input inside an
    /// element is an error here, so callers never see a truncated file as complete.
    fn next(&mut self) -> Result<(Event<'a>, usize)> {
        let off = self.reader.buffer_position() as usize;
        match self.reader.read_event() {
            Ok(Event::Start(e)) => {
                self.open.push(off);
                Ok((Event::Start(e), off))
            }
            Ok(Event::End(e)) => {
                self.open.pop();
                Ok((Event::End(e), off))
            }
            Ok(Event::Eof) => match self.open.last().copied() {
                Some(o) => {
                    let name = self.name_at(o);
                    let opened = self.line(o);
                    let end = self.bytes.len();
                    Err(self.err(
                        end,
                        "end of file",
                        format!("the file ends inside <{name}> (opened on line {opened})"),
                        FIX_DAMAGED,
                    ))
                }
                None => Ok((Event::Eof, off)),
            },
            Ok(ev) => Ok((ev, off)),
            Err(e) => {
                let at = (self.reader.error_position() as usize).max(off);
                let what = match self.open.last().copied() {
                    Some(o) => format!("inside <{}>", self.name_at(o)),
                    None => "before the root element".to_string(),
                };
                Err(self.err(at, what, format!("malformed XML ({e})"), FIX_DAMAGED))
            }
        }
    }

    /// The span of the attributes of `e`, the element just read, whose `<` is at `off`.
    /// The slice reader lends the element's bytes from the input, so the attribute text
    /// is found by its address, which cannot drift from the input as counted positions
    /// could; the count from the reader's position is the fallback.
    fn span(&self, e: &BytesStart, off: usize, is_start: bool, context: Option<i64>) -> Span {
        let raw = e.attributes_raw();
        let start = (raw.as_ptr() as usize).wrapping_sub(self.bytes.as_ptr() as usize);
        let attrs = if start <= self.bytes.len() && raw.len() <= self.bytes.len() - start {
            (start, start + raw.len())
        } else {
            let end = self.reader.buffer_position() as usize;
            let a = (off + 1 + e.name().as_ref().len()).min(end);
            (a, end.saturating_sub(if is_start { 1 } else { 2 }).max(a))
        };
        Span {
            off,
            attrs,
            context,
        }
    }

    /// Call `f` on every attribute of `e`; a malformed attribute is an error naming
    /// the element.
    fn attrs(
        &mut self,
        e: &BytesStart,
        off: usize,
        mut f: impl FnMut(&Attribute) -> std::result::Result<(), String>,
    ) -> Result<()> {
        for a in e.attributes() {
            let res = match a {
                Ok(a) => f(&a),
                Err(err) => Err(format!("malformed attribute ({err})")),
            };
            if let Err(problem) = res {
                let name = lossy(e.name().as_ref());
                return Err(self.err(off, format!("<{name}>"), problem, FIX_DAMAGED));
            }
        }
        Ok(())
    }
}

fn num(v: &[u8]) -> Option<f64> {
    let v: f64 = std::str::from_utf8(v).ok()?.trim().parse().ok()?;
    v.is_finite().then_some(v)
}

fn int(v: &[u8]) -> Option<i64> {
    let s = std::str::from_utf8(v).ok()?.trim();
    s.parse::<i64>().ok().or_else(|| {
        let f: f64 = s.parse().ok()?;
        (f.fract() == 0.0 && f.abs() < 9e15).then_some(f as i64)
    })
}

fn text(a: &Attribute) -> std::result::Result<String, String> {
    a.unescape_value()
        .map(|v| v.into_owned())
        .map_err(|e| format!("attribute {} unreadable ({e})", lossy(a.key.as_ref())))
}

/// Parse TrackMate XML: a session file (`<TrackMate>` root) or the "Export tracks to
/// XML" layout (`<Tracks>` root), told apart by the root element.
pub fn parse_trackmate_xml(
    bytes: impl AsRef<[u8]>,
    path: &Path,
    opts: &ReadOptions,
) -> Result<TrackSet> {
    // quick-xml skips a byte-order mark and counts positions after it.
    let bytes = bytes.as_ref();
    let bytes = bytes
        .strip_prefix(b"\xef\xbb\xbf".as_slice())
        .unwrap_or(bytes);
    let mut xml = Xml::new(bytes, path);
    loop {
        let (ev, off) = xml.next()?;
        match ev {
            Event::Start(e) => {
                return match e.name().as_ref() {
                    b"TrackMate" => parse_session(&mut xml, opts),
                    b"Tracks" => parse_simple(&mut xml, &e, off, opts),
                    other => {
                        let other = lossy(other);
                        Err(xml.err(
                            off,
                            format!("root element <{other}>"),
                            "neither a TrackMate session (<TrackMate>) nor a track export (<Tracks>)",
                            "give the file TrackMate's File > Save writes, or its 'Export tracks to XML file' action",
                        ))
                    }
                };
            }
            Event::Empty(e) => {
                let name = lossy(e.name().as_ref());
                return Err(xml.err(
                    off,
                    format!("root element <{name}/>"),
                    "the root element is empty: no spots or tracks",
                    "save the TrackMate session (File > Save) after tracking",
                ));
            }
            Event::Text(t) if !t.iter().all(|c| c.is_ascii_whitespace()) => {
                return Err(xml.err(
                    off,
                    "before the root element",
                    "text where an XML element should start: not an XML file",
                    "give a TrackMate session (.xml from File > Save) or a CSV of spots",
                ));
            }
            Event::Eof => {
                return Err(xml.err(
                    off,
                    "root element",
                    "no XML element in the file (empty?)",
                    "give a TrackMate session (.xml from File > Save) or a CSV of spots",
                ))
            }
            _ => {}
        }
    }
}

/// Length scale to mm from a unit attribute; missing or empty units warn (as an empty
/// "( )" units cell does in a CSV) and fall back to `--pixel-size` or mm.
fn xml_length_scale(
    unit: Option<&str>,
    (line, what): (usize, &str),
    opts: &ReadOptions,
    path: &Path,
    warnings: &mut Vec<String>,
) -> Result<f64> {
    let stated = match unit {
        Some(u) => length_scale(u, opts.pixel_size, path, &format!("line {line}, {what}"))?,
        None => None,
    };
    Ok(match stated {
        Some(s) => {
            if opts.pixel_size.is_some() && unit.is_some_and(|u| !u.contains("pix")) {
                warnings.push(format!(
                    "--pixel-size ignored: {what} states positions in {}",
                    unit.unwrap_or("").trim()
                ));
            }
            s
        }
        None => {
            let how = if unit.is_some() { "empty" } else { "no" };
            match opts.pixel_size {
                Some(p) => {
                    warnings.push(format!(
                        "{how} {what}: positions taken as pixels of {p} mm (--pixel-size)"
                    ));
                    p
                }
                None => {
                    warnings.push(format!(
                        "{how} {what}: positions taken as mm (give --pixel-size, or pixel_size= in Python, if they are pixels)"
                    ));
                    1.0
                }
            }
        }
    })
}

/// Seconds per time unit from a unit attribute; `None` when times count frames.
fn xml_time_scale(
    unit: Option<&str>,
    (line, what): (usize, &str),
    path: &Path,
    warnings: &mut Vec<String>,
) -> Result<Option<f64>> {
    let place = format!("line {line}, {what}");
    match unit
        .map(|u| time_scale(u, path, &place))
        .transpose()?
        .flatten()
    {
        Some(s) => Ok(s),
        None => {
            let how = if unit.is_some() { "empty" } else { "no" };
            warnings.push(format!("{how} {what}: times taken as seconds"));
            Ok(Some(1.0))
        }
    }
}

/// The "Export tracks to XML" layout: `<Tracks spaceUnits frameInterval timeUnits>`
/// holding `<particle>` elements of `<detection t= x= y= />`, `t` the frame number.
/// Particles are numbered from 0 in file order.
fn parse_simple(
    xml: &mut Xml,
    root: &BytesStart,
    root_off: usize,
    opts: &ReadOptions,
) -> Result<TrackSet> {
    let path = xml.path;
    let (mut space, mut fi, mut tunit) = (None, None, None);
    xml.attrs(root, root_off, |a| {
        match a.key.as_ref() {
            b"spaceUnits" => space = Some(text(a)?),
            b"frameInterval" => fi = Some(text(a)?),
            b"timeUnits" => tunit = Some(text(a)?),
            _ => {}
        }
        Ok(())
    })?;
    let mut warnings = Vec::new();
    let root_line = xml.line(root_off);
    let lscale = xml_length_scale(
        space.as_deref(),
        (root_line, "<Tracks> attribute spaceUnits"),
        opts,
        path,
        &mut warnings,
    )?;
    let tscale = xml_time_scale(
        tunit.as_deref(),
        (root_line, "<Tracks> attribute timeUnits"),
        path,
        &mut warnings,
    )?;
    let file_dt = fi.as_deref().and_then(|v| num(v.as_bytes()));
    let frame_interval =
        match (opts.frame_interval, file_dt, tscale) {
            (Some(d), _, _) => d,
            (None, Some(d), Some(s)) if d > 0.0 => d * s,
            (None, _, None) => return Err(xml.err(
                root_off,
                "<Tracks> attribute timeUnits",
                "times are in frames",
                "give the frame interval (--frame-interval SECONDS, or frame_interval= in Python)",
            )),
            (None, _, _) => {
                let problem = match &fi {
                    Some(v) => format!("frameInterval '{v}' is not a positive number"),
                    None => "no frameInterval attribute".into(),
                };
                return Err(xml.err(
                root_off,
                "<Tracks> attribute frameInterval",
                problem,
                "give the frame interval (--frame-interval SECONDS, or frame_interval= in Python)",
            ));
            }
        };
    let mut raw: BTreeMap<i64, RawTrack> = BTreeMap::new();
    let mut pid: i64 = -1;
    // Depth below the root, and the depth of the open <particle> if any: detections
    // count only as direct children of a particle.
    let mut depth = 0usize;
    let mut particle_depth: Option<usize> = None;
    loop {
        let (ev, off) = xml.next()?;
        let is_start = matches!(ev, Event::Start(_));
        match ev {
            Event::Start(ref e) | Event::Empty(ref e) => {
                match e.name().as_ref() {
                    b"particle" if depth == 0 => {
                        pid += 1;
                        raw.entry(pid).or_default();
                        if is_start {
                            particle_depth = Some(depth + 1);
                        }
                    }
                    b"detection" if particle_depth == Some(depth) => {
                        let (mut t, mut x, mut y) = (None, None, None);
                        xml.attrs(e, off, |a| {
                            match a.key.as_ref() {
                                b"t" => t = num(&a.value),
                                b"x" => x = num(&a.value),
                                b"y" => y = num(&a.value),
                                _ => {}
                            }
                            Ok(())
                        })?;
                        let entry = raw.entry(pid).or_default();
                        match (t, x, y) {
                            (Some(t), Some(x), Some(y)) => entry.spots.push(RawSpot {
                                frame: Some(t.round() as i64),
                                t: None,
                                x: x * lscale,
                                y: y * lscale,
                            }),
                            _ => {
                                entry.bad_rows += 1;
                                if entry.bad_rows <= 3 {
                                    let line = xml.line(off);
                                    entry.warnings.push(format!(
                                        "line {line}: <detection> without numeric t, x, y dropped"
                                    ));
                                }
                            }
                        }
                    }
                    _ => {}
                }
                if is_start {
                    depth += 1;
                }
            }
            Event::End(_) => {
                if depth == 0 {
                    break;
                }
                if particle_depth == Some(depth) {
                    particle_depth = None;
                }
                depth -= 1;
            }
            Event::Eof => break,
            _ => {}
        }
    }
    raw.retain(|_, r| !r.spots.is_empty() || r.bad_rows > 0);
    assemble(raw, path, Some(frame_interval), warnings)
}

/// One `<Spot>` of `AllSpots`, in file units.
struct SessionSpot {
    id: i64,
    frame: Option<i64>,
    t: Option<f64>,
    x: f64,
    y: f64,
    /// Offset of the element, for messages.
    off: usize,
    /// Line of the element when a coordinate is missing (0 when the spot is usable).
    bad_line: usize,
}

struct SessionTrack {
    id: i64,
    name: String,
    off: usize,
    /// Its edges in the file-ordered edge table (a track's edges are contiguous).
    edges: std::ops::Range<usize>,
}

/// Where one `<Spot>` or `<Edge>` start tag lies, so that its attributes can be read
/// on a second thread while the sequential pass checks the markup.
struct Span {
    /// Offset of the `<`.
    off: usize,
    /// The attribute text: `bytes[attrs.0..attrs.1]`.
    attrs: (usize, usize),
    /// For a spot, the frame of its `SpotsInFrame`; for an edge, the index of its track.
    context: Option<i64>,
}

/// Walk the attributes of one start tag (the text after the element name), calling
/// `f(key, raw value)` until it returns false (the caller has all it needs; quick-xml
/// has already found the tag's end, so stopping early skips only unread features).
/// This stands in for quick-xml's attribute iterator on the
/// million-fold elements because it skips the duplicate-key check (quadratic in the
/// thirty-odd features TrackMate writes per spot) while still refusing broken syntax.
fn scan_attrs<'b>(
    raw: &'b [u8],
    mut f: impl FnMut(&'b [u8], &'b [u8]) -> bool,
) -> std::result::Result<(), String> {
    let n = raw.len();
    let mut i = 0;
    let shown = |k: &[u8]| lossy(&k[..k.len().min(40)]);
    loop {
        let ws = i;
        while i < n && raw[i].is_ascii_whitespace() {
            i += 1;
        }
        if i == n {
            return Ok(());
        }
        let Some(eq) = memchr::memchr(b'=', &raw[i..]) else {
            return Err(format!("attribute {} without a value", shown(&raw[i..])));
        };
        let mut key = &raw[i..i + eq];
        while let [rest @ .., last] = key {
            if !last.is_ascii_whitespace() {
                break;
            }
            key = rest;
        }
        if key.is_empty() {
            return Err("a '=' without an attribute name".into());
        }
        if ws == i {
            return Err(format!("no space before attribute {}", shown(key)));
        }
        if key
            .iter()
            .any(|c| c.is_ascii_whitespace() || *c == b'"' || *c == b'\'')
        {
            return Err(format!("attribute {} without a value", shown(key)));
        }
        i += eq + 1;
        while i < n && raw[i].is_ascii_whitespace() {
            i += 1;
        }
        let q = match raw.get(i) {
            Some(&q) if q == b'"' || q == b'\'' => q,
            _ => return Err(format!("value of attribute {} not in quotes", shown(key))),
        };
        i += 1;
        let Some(len) = memchr::memchr(q, &raw[i..]) else {
            return Err(format!(
                "value of attribute {} has no closing quote",
                shown(key)
            ));
        };
        if !f(key, &raw[i..i + len]) {
            return Ok(());
        }
        i += len + 1;
    }
}

/// A `<Spot>` read from its span; `Err((offset, what, problem))` for one that cannot be.
fn read_spot(bytes: &[u8], sp: &Span) -> std::result::Result<SessionSpot, (usize, String, String)> {
    let (mut id, mut x, mut y, mut t, mut frame) = (None, None, None, None, None);
    let mut found = 0;
    scan_attrs(&bytes[sp.attrs.0..sp.attrs.1], |k, v| {
        match k {
            b"ID" => id = int(v),
            b"POSITION_X" => x = num(v),
            b"POSITION_Y" => y = num(v),
            b"POSITION_T" => t = num(v),
            b"FRAME" => frame = int(v),
            _ => return true,
        }
        found += 1;
        found < 5
    })
    .map_err(|p| {
        (
            sp.off,
            "<Spot>".to_string(),
            format!("malformed attribute: {p}"),
        )
    })?;
    let Some(id) = id else {
        return Err((
            sp.off,
            "<Spot> attribute ID".into(),
            "a spot without a numeric ID (edges cannot refer to it)".into(),
        ));
    };
    let frame = frame.or(sp.context);
    let bad = x.is_none() || y.is_none() || (frame.is_none() && t.is_none());
    Ok(SessionSpot {
        id,
        frame,
        t,
        x: x.unwrap_or(f64::NAN),
        y: y.unwrap_or(f64::NAN),
        off: sp.off,
        // Marked here, numbered later by the forward-only line counter.
        bad_line: usize::from(bad),
    })
}

/// An `<Edge>` read from its span: (track index, source ID, target ID, offset).
type EdgeRec = (usize, i64, i64, usize);

fn read_edge(
    bytes: &[u8],
    sp: &Span,
) -> std::result::Result<Option<EdgeRec>, (usize, String, String)> {
    let (mut s, mut g) = (None, None);
    scan_attrs(&bytes[sp.attrs.0..sp.attrs.1], |k, v| {
        match k {
            b"SPOT_SOURCE_ID" => s = int(v),
            b"SPOT_TARGET_ID" => g = int(v),
            _ => return true,
        }
        s.is_none() || g.is_none()
    })
    .map_err(|p| {
        (
            sp.off,
            "<Edge>".to_string(),
            format!("malformed attribute: {p}"),
        )
    })?;
    match (s, g) {
        (Some(s), Some(g)) => Ok(sp.context.map(|t| (t as usize, s, g, sp.off))),
        _ => {
            let which = if s.is_none() {
                "SPOT_SOURCE_ID"
            } else {
                "SPOT_TARGET_ID"
            };
            Err((
                sp.off,
                format!("<Edge> attribute {which}"),
                format!("an edge without a numeric {which}"),
            ))
        }
    }
}

/// A failure found while reading a span: (offset, element/attribute, problem).
type Fail = (usize, String, String);

/// Spans on their way to the attribute-reading thread.
enum Batch {
    Spots(Vec<Span>),
    Edges(Vec<Span>),
}

/// Collects spans into batches for the second thread, so that reading the attributes
/// (most of the work in a session file) overlaps the sequential markup pass.
/// Small files keep their batches (`tx` None) and read them afterwards, since a
/// thread costs more than it saves there.
struct Pipe {
    tx: Option<std::sync::mpsc::SyncSender<Batch>>,
    held: Vec<Batch>,
    spots: Vec<Span>,
    edges: Vec<Span>,
}

impl Pipe {
    const BATCH: usize = 4096;

    fn send(&mut self, b: Batch) {
        match &self.tx {
            // A closed channel means the reader thread has stopped at a failure.
            Some(tx) => {
                let _ = tx.send(b);
            }
            None => self.held.push(b),
        }
    }

    fn spot(&mut self, sp: Span) {
        self.spots.push(sp);
        if self.spots.len() == Self::BATCH {
            let b = std::mem::replace(&mut self.spots, Vec::with_capacity(Self::BATCH));
            self.send(Batch::Spots(b));
        }
    }

    fn edge(&mut self, sp: Span) {
        self.edges.push(sp);
        if self.edges.len() == Self::BATCH {
            let b = std::mem::replace(&mut self.edges, Vec::with_capacity(Self::BATCH));
            self.send(Batch::Edges(b));
        }
    }

    /// Send the last batches and close the channel; the batches held, if any.
    fn finish(mut self) -> Vec<Batch> {
        let (s, e) = (
            std::mem::take(&mut self.spots),
            std::mem::take(&mut self.edges),
        );
        self.send(Batch::Spots(s));
        self.send(Batch::Edges(e));
        self.held
    }
}

/// What the reader thread returns: spots and edges in file order, and the first
/// failure in file order (of spots and of edges, the earlier), whatever the timing.
struct Parsed {
    spots: Vec<SessionSpot>,
    edges: Vec<EdgeRec>,
    fail: Option<Fail>,
}

fn read_batches(bytes: &[u8], rx: impl IntoIterator<Item = Batch>) -> Parsed {
    let (mut spots, mut edges) = (Vec::new(), Vec::new());
    let (mut spot_fail, mut edge_fail): (Option<Fail>, Option<Fail>) = (None, None);
    for b in rx {
        match b {
            Batch::Spots(v) if spot_fail.is_none() => {
                for sp in &v {
                    match read_spot(bytes, sp) {
                        Ok(s) => spots.push(s),
                        Err(f) => {
                            spot_fail = Some(f);
                            break;
                        }
                    }
                }
            }
            Batch::Edges(v) if edge_fail.is_none() => {
                for sp in &v {
                    match read_edge(bytes, sp) {
                        Ok(e) => edges.extend(e),
                        Err(f) => {
                            edge_fail = Some(f);
                            break;
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Parsed {
        spots,
        edges,
        fail: spot_fail.into_iter().chain(edge_fail).min_by_key(|f| f.0),
    }
}

/// Where the parser is in the session tree; only the elements read are told apart.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    TrackMate,
    Model,
    AllSpots,
    SpotsInFrame,
    AllTracks,
    Track,
    FilteredTracks,
    Settings,
    Other,
}

/// The session file: spots from `Model/AllSpots`, tracks from the edges of
/// `Model/AllTracks` restricted to `Model/FilteredTracks`, units from `Model`'s
/// `spatialunits`/`timeunits`, the frame interval from `Settings/ImageData@timeinterval`.
fn parse_session(xml: &mut Xml, opts: &ReadOptions) -> Result<TrackSet> {
    let path = xml.path;
    let mut kinds = vec![Kind::TrackMate];
    let mut model: Option<(Option<String>, Option<String>, usize)> = None;
    let mut seen_spots = false;
    let mut seen_tracks = false;
    let mut tracks: Vec<SessionTrack> = Vec::new();
    let mut filtered: Option<Vec<i64>> = None;
    let mut image_dt: Option<(Option<String>, usize)> = None;
    let mut frame_here: Option<i64> = None;
    let bytes = xml.bytes;
    let threaded = bytes.len() >= 4 << 20;
    let (tx, rx) = std::sync::mpsc::sync_channel::<Batch>(64);
    let (pass, parsed) = std::thread::scope(|sc| {
        let reader = threaded.then(|| sc.spawn(move || read_batches(bytes, rx)));
        let mut pipe = Pipe {
            tx: threaded.then_some(tx),
            held: Vec::new(),
            spots: Vec::with_capacity(Pipe::BATCH),
            edges: Vec::with_capacity(Pipe::BATCH),
        };
        let pass = (|| -> Result<()> {
            loop {
                let (ev, off) = xml.next()?;
                let is_start = matches!(ev, Event::Start(_));
                match ev {
                    Event::Start(ref e) | Event::Empty(ref e) => {
                        let parent = *kinds.last().unwrap_or(&Kind::Other);
                        let kind = match (parent, e.name().as_ref()) {
                            (Kind::TrackMate, b"Model") => {
                                let (mut su, mut tu) = (None, None);
                                xml.attrs(e, off, |a| {
                                    match a.key.as_ref() {
                                        b"spatialunits" => su = Some(text(a)?),
                                        b"timeunits" => tu = Some(text(a)?),
                                        _ => {}
                                    }
                                    Ok(())
                                })?;
                                model = Some((su, tu, off));
                                Kind::Model
                            }
                            (Kind::Model, b"AllSpots") => {
                                seen_spots = true;
                                Kind::AllSpots
                            }
                            (Kind::AllSpots, b"SpotsInFrame") => {
                                let mut f = None;
                                xml.attrs(e, off, |a| {
                                    if a.key.as_ref() == b"frame" {
                                        f = int(&a.value);
                                    }
                                    Ok(())
                                })?;
                                frame_here = f;
                                Kind::SpotsInFrame
                            }
                            (Kind::SpotsInFrame | Kind::AllSpots, b"Spot") => {
                                let frame = if parent == Kind::SpotsInFrame {
                                    frame_here
                                } else {
                                    None
                                };
                                pipe.spot(xml.span(e, off, is_start, frame));
                                Kind::Other
                            }
                            (Kind::Model, b"AllTracks") => {
                                seen_tracks = true;
                                Kind::AllTracks
                            }
                            (Kind::AllTracks, b"Track") => {
                                let (mut id, mut name) = (None, String::new());
                                xml.attrs(e, off, |a| {
                                    match a.key.as_ref() {
                                        b"TRACK_ID" => id = int(&a.value),
                                        b"name" => name = text(a)?,
                                        _ => {}
                                    }
                                    Ok(())
                                })?;
                                let Some(id) = id else {
                                    return Err(xml.err(
                                        off,
                                        "<Track> attribute TRACK_ID",
                                        "a track without a numeric TRACK_ID",
                                        FIX_DAMAGED,
                                    ));
                                };
                                tracks.push(SessionTrack {
                                    id,
                                    name,
                                    off,
                                    edges: 0..0,
                                });
                                Kind::Track
                            }
                            (Kind::Track, b"Edge") => {
                                let track = tracks.len().checked_sub(1).map(|t| t as i64);
                                pipe.edge(xml.span(e, off, is_start, track));
                                Kind::Other
                            }
                            (Kind::Model, b"FilteredTracks") => {
                                filtered.get_or_insert_with(Vec::new);
                                Kind::FilteredTracks
                            }
                            (Kind::FilteredTracks, b"TrackID") => {
                                let mut id = None;
                                xml.attrs(e, off, |a| {
                                    if a.key.as_ref() == b"TRACK_ID" {
                                        id = int(&a.value);
                                    }
                                    Ok(())
                                })?;
                                let Some(id) = id else {
                                    return Err(xml.err(
                                        off,
                                        "<TrackID> attribute TRACK_ID",
                                        "a filtered-track entry without a numeric TRACK_ID",
                                        FIX_DAMAGED,
                                    ));
                                };
                                filtered.get_or_insert_with(Vec::new).push(id);
                                Kind::Other
                            }
                            (Kind::TrackMate, b"Settings") => Kind::Settings,
                            (Kind::Settings, b"ImageData") => {
                                let mut ti = None;
                                xml.attrs(e, off, |a| {
                                    if a.key.as_ref() == b"timeinterval" {
                                        ti = Some(text(a)?);
                                    }
                                    Ok(())
                                })?;
                                image_dt = Some((ti, off));
                                Kind::Other
                            }
                            _ => Kind::Other,
                        };
                        if is_start {
                            kinds.push(kind);
                        }
                    }
                    Event::End(_) => {
                        kinds.pop();
                        if kinds.is_empty() {
                            break;
                        }
                    }
                    Event::Eof => break,
                    _ => {}
                }
            }
            Ok(())
        })();
        let held = pipe.finish();
        let parsed = match reader {
            Some(r) => r.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
            None => read_batches(bytes, held),
        };
        (pass, parsed)
    });
    pass?;
    let Parsed {
        mut spots,
        edges,
        fail,
    } = parsed;
    if let Some((off, what, problem)) = fail {
        return Err(xml.err(off, what, problem, FIX_DAMAGED));
    }
    for s in spots.iter_mut().filter(|s| s.bad_line > 0) {
        s.bad_line = xml.line(s.off);
    }
    for (k, e) in edges.iter().enumerate() {
        let r = &mut tracks[e.0].edges;
        if r.start == r.end {
            *r = k..k + 1;
        } else {
            r.end = k + 1;
        }
    }
    let end = xml.bytes.len();
    let Some((su, tu, model_off)) = model else {
        return Err(xml.err(
            end,
            "<TrackMate>",
            "no <Model> element: the session holds no spots or tracks",
            "save the session from TrackMate (File > Save) after detection and tracking",
        ));
    };
    if !seen_spots {
        return Err(xml.err(
            model_off,
            "<Model>",
            "no <AllSpots> element",
            "save the session from TrackMate (File > Save) after detection and tracking",
        ));
    }
    if !seen_tracks {
        return Err(xml.err(
            model_off,
            "<Model>",
            "no <AllTracks> element: the session was saved before tracking",
            "run the tracking step in TrackMate, then save the session again",
        ));
    }

    // Units and frame interval.
    let mut warnings = Vec::new();
    let model_line = xml.line(model_off);
    let lscale = xml_length_scale(
        su.as_deref(),
        (model_line, "<Model> attribute spatialunits"),
        opts,
        path,
        &mut warnings,
    )?;
    let tscale = xml_time_scale(
        tu.as_deref(),
        (model_line, "<Model> attribute timeunits"),
        path,
        &mut warnings,
    )?;
    if tscale.is_none() && opts.frame_interval.is_none() {
        return Err(xml.err(
            model_off,
            "<Model> attribute timeunits",
            "times are in frames",
            "give the frame interval (--frame-interval SECONDS, or frame_interval= in Python)",
        ));
    }
    let frame_interval = match (opts.frame_interval, &image_dt, tscale) {
        (Some(d), _, _) => Some(d),
        (None, Some((Some(v), off)), Some(s)) => match num(v.as_bytes()) {
            Some(d) if d > 0.0 => Some(d * s),
            _ => {
                let line = xml.line(*off);
                warnings.push(format!(
                    "line {line}: <ImageData> attribute timeinterval '{v}' is not a positive number: frame interval inferred from POSITION_T and FRAME"
                ));
                None
            }
        },
        _ => {
            warnings.push(
                "no <Settings>/<ImageData> timeinterval: frame interval inferred from POSITION_T and FRAME"
                    .into(),
            );
            None
        }
    };

    // Spots by ID.
    spots.sort_unstable_by_key(|s| s.id);
    if let Some(w) = spots.windows(2).find(|w| w[0].id == w[1].id) {
        let (id, a, b) = (w[0].id, w[0].off.min(w[1].off), w[0].off.max(w[1].off));
        let first = xml.line(a);
        return Err(xml.err(
            b,
            "<Spot> attribute ID",
            format!("spot ID {id} appears twice (first on line {first})"),
            FIX_DAMAGED,
        ));
    }
    // Edges look spots up by ID twice each: through a direct table when IDs are dense
    // (TrackMate numbers spots from 0 as it creates them), else by binary search.
    let (id0, id1) = (
        spots.first().map_or(0, |s| s.id),
        spots.last().map_or(0, |s| s.id),
    );
    let span = (id1 as i128 - id0 as i128) as u128;
    let table: Option<Vec<u32>> = (span < 4 * spots.len() as u128 + 16).then(|| {
        let mut t = vec![u32::MAX; span as usize + 1];
        for (i, s) in spots.iter().enumerate() {
            t[(s.id - id0) as usize] = i as u32;
        }
        t
    });
    let find = |id: i64| match &table {
        Some(t) => id
            .checked_sub(id0)
            .and_then(|k| usize::try_from(k).ok())
            .and_then(|k| t.get(k))
            .filter(|&&i| i != u32::MAX)
            .map(|&i| i as usize),
        None => spots.binary_search_by_key(&id, |s| s.id).ok(),
    };

    // Tracks kept: those FilteredTracks lists, or all.
    tracks.sort_by_key(|t| t.id);
    if let Some(w) = tracks.windows(2).find(|w| w[0].id == w[1].id) {
        let (id, off) = (w[1].id, w[0].off.max(w[1].off));
        return Err(xml.err(
            off,
            "<Track> attribute TRACK_ID",
            format!("TRACK_ID {id} appears twice"),
            FIX_DAMAGED,
        ));
    }
    let n_all_tracks = tracks.len();
    match &mut filtered {
        Some(ids) => {
            ids.sort_unstable();
            ids.dedup();
            let absent: Vec<i64> = ids
                .iter()
                .copied()
                .filter(|id| tracks.binary_search_by_key(id, |t| t.id).is_err())
                .collect();
            if !absent.is_empty() {
                let shown: Vec<String> = absent.iter().take(5).map(|i| i.to_string()).collect();
                warnings.push(format!(
                    "<FilteredTracks> lists {} tracks absent from <AllTracks> ({}{}): ignored",
                    absent.len(),
                    shown.join(", "),
                    if absent.len() > 5 { ", ..." } else { "" }
                ));
            }
            tracks.retain(|t| ids.binary_search(&t.id).is_ok());
            if tracks.is_empty() {
                return Err(xml.err(
                    model_off,
                    "<Model> element <FilteredTracks>",
                    format!("none of the {n_all_tracks} tracks passes the session's track filters"),
                    "relax the track filters in TrackMate and save the session again",
                ));
            }
        }
        None => warnings.push(format!(
            "no <FilteredTracks>: all {n_all_tracks} tracks of <AllTracks> read"
        )),
    }
    if tracks.is_empty() {
        return Err(xml.err(
            model_off,
            "<Model> element <AllTracks>",
            "the session holds no tracks",
            "run the tracking step in TrackMate, then save the session again",
        ));
    }

    // Successor/predecessor counts over the kept tracks; each spot on one track only.
    const NONE: u32 = u32::MAX;
    let n = spots.len();
    let mut outdeg = vec![0u32; n];
    let mut indeg = vec![0u32; n];
    let mut owner = vec![NONE; n];
    let key = |i: usize| {
        let s = &spots[i];
        (s.frame.map(|f| f as f64).or(s.t).unwrap_or(0.0), s.id)
    };
    let mut resolved: Vec<Vec<(u32, u32)>> = Vec::with_capacity(tracks.len());
    for (ti, tr) in tracks.iter().enumerate() {
        let mut es = Vec::with_capacity(tr.edges.len());
        for &(_, s, g, off) in &edges[tr.edges.clone()] {
            let (Some(mut a), Some(mut b)) = (find(s), find(g)) else {
                let (which, id) = if find(s).is_none() {
                    ("SPOT_SOURCE_ID", s)
                } else {
                    ("SPOT_TARGET_ID", g)
                };
                return Err(xml.err(
                    off,
                    format!("<Edge> attribute {which}"),
                    format!(
                        "track {} links spot ID {id}, which <AllSpots> does not hold",
                        tr.id
                    ),
                    FIX_DAMAGED,
                ));
            };
            if a == b {
                return Err(xml.err(
                    off,
                    "<Edge>",
                    format!("track {} links spot ID {s} to itself", tr.id),
                    FIX_DAMAGED,
                ));
            }
            if key(a) > key(b) {
                std::mem::swap(&mut a, &mut b);
            }
            for i in [a, b] {
                if owner[i] == NONE {
                    owner[i] = ti as u32;
                } else if owner[i] != ti as u32 {
                    let other = tracks[owner[i] as usize].id;
                    return Err(xml.err(
                        off,
                        "<Edge>",
                        format!("spot ID {} is on tracks {other} and {}", spots[i].id, tr.id),
                        FIX_DAMAGED,
                    ));
                }
            }
            outdeg[a] += 1;
            indeg[b] += 1;
            es.push((a as u32, b as u32));
        }
        resolved.push(es);
    }

    // Cut at branch points: keep an edge only where its source has one successor and
    // its target one predecessor; what remains are paths, walked from their heads.
    let mut next = vec![NONE; n];
    let mut has_prev = vec![false; n];
    let mut visited = vec![false; n];
    let mut next_id = tracks
        .iter()
        .map(|t| t.id)
        .max()
        .unwrap_or(0)
        .saturating_add(1);
    let first_extra = next_id;
    let (mut n_branching, mut n_pieces, mut n_branch_points) = (0usize, 0usize, 0usize);
    let mut raw: BTreeMap<i64, RawTrack> = BTreeMap::new();
    let mut on_tracks = 0usize;
    for (tr, es) in tracks.iter().zip(&resolved) {
        let mut members: Vec<usize> = es
            .iter()
            .flat_map(|&(a, b)| [a as usize, b as usize])
            .collect();
        members.sort_unstable();
        members.dedup();
        on_tracks += members.len();
        for &(a, b) in es {
            let (a, b) = (a as usize, b as usize);
            if outdeg[a] == 1 && indeg[b] == 1 {
                next[a] = b as u32;
                has_prev[b] = true;
            }
        }
        let branch_points = members
            .iter()
            .filter(|&&i| outdeg[i] > 1 || indeg[i] > 1)
            .count();
        // Heads first (earliest first); then anything left, which only a cycle of
        // same-frame spots could leave.
        let mut starts: Vec<usize> = members.iter().copied().filter(|&i| !has_prev[i]).collect();
        starts.sort_by(|&i, &j| {
            key(i)
                .partial_cmp(&key(j))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        let mut rest: Vec<usize> = members.clone();
        rest.sort_by(|&i, &j| {
            key(i)
                .partial_cmp(&key(j))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        let mut pieces: Vec<Vec<usize>> = Vec::new();
        for &h in starts.iter().chain(rest.iter()) {
            if visited[h] {
                continue;
            }
            let mut piece = Vec::new();
            let mut i = h;
            loop {
                visited[i] = true;
                piece.push(i);
                let nx = next[i];
                if nx == NONE || visited[nx as usize] {
                    break;
                }
                i = nx as usize;
            }
            pieces.push(piece);
        }
        let k = pieces.len();
        if k > 1 {
            n_branching += 1;
            n_pieces += k;
            n_branch_points += branch_points;
        }
        for (j, piece) in pieces.into_iter().enumerate() {
            let id = if j == 0 {
                tr.id
            } else {
                let id = next_id;
                next_id = next_id.saturating_add(1);
                id
            };
            let mut rt = RawTrack::default();
            if k > 1 {
                let name = if tr.name.is_empty() {
                    String::new()
                } else {
                    format!(" ('{}')", tr.name)
                };
                rt.warnings.push(format!(
                    "piece {} of {k} of TrackMate track {}{name}, cut at its {branch_points} branch points (splits or merges)",
                    j + 1,
                    tr.id
                ));
            }
            for i in piece {
                let s = &spots[i];
                if s.bad_line > 0 {
                    rt.bad_rows += 1;
                    if rt.bad_rows <= 3 {
                        rt.warnings.push(format!(
                            "line {}: <Spot ID=\"{}\"> without numeric POSITION_X, POSITION_Y and FRAME or POSITION_T, dropped",
                            s.bad_line, s.id
                        ));
                    }
                    continue;
                }
                // Times counted in frames stand in for a missing FRAME.
                let (frame, t) = match tscale {
                    Some(sc) => (s.frame, s.t.map(|t| t * sc)),
                    None => (s.frame.or(s.t.map(|t| t.round() as i64)), None),
                };
                rt.spots.push(RawSpot {
                    frame,
                    t,
                    x: s.x * lscale,
                    y: s.y * lscale,
                });
            }
            raw.insert(id, rt);
        }
    }
    if n_branching > 0 {
        warnings.push(format!(
            "{n_branching} branching tracks (splits or merges at {n_branch_points} spots) cut into {n_pieces} linear pieces; pieces after the first of each are numbered from {first_extra} and their warnings name the TrackMate track"
        ));
    }
    if on_tracks < n {
        warnings.push(format!(
            "{} of {n} spots in <AllSpots> are on no {}track: ignored",
            n - on_tracks,
            if filtered.is_some() { "filtered " } else { "" }
        ));
    }
    assemble(raw, path, frame_interval, warnings)
}

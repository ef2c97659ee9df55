//! TrackMate's two XML layouts, read by one streaming pass (quick-xml) over the bytes:
//!
//! - the session file that `File > Save` writes (`<TrackMate>` / `<Model>` with
//!   `AllSpots`, `AllTracks` as edge lists and `FilteredTracks`; `Settings/ImageData`),
//!   which is the file most users have;
//! - the "Export tracks to XML" layout (`<Tracks>` / `<particle>` / `<detection>`).
//!
//! Session files of a million spots run to hundreds of megabytes, so nothing here may
//! be quadratic and little may be slow: the file streams through one buffer, line
//! numbers come from a counter that only moves forward with the bytes consumed, runs of
//! plain `<Spot .../>` and `<Edge .../>` elements are read straight from the buffer,
//! checked against the layout of the tag before (quick-xml reads the rest and anything
//! irregular), edges find their spots through a direct ID table (or binary search),
//! and tracks are assembled one a rayon task.
//!
//! The file must be well formed to the end. A session cut short loses tracks silently
//! if the reader stops at the break, so truncation and malformed markup are errors
//! naming the line and the element, never a partial read.

use super::{assemble, length_scale, stage, time_scale, RawSpot, RawTrack, ReadOptions, TrackSet};
use crate::error::{Error, Result};
use quick_xml::events::{attributes::Attribute, BytesStart, Event};
use quick_xml::Reader;
use std::collections::BTreeMap;
use std::io::{BufRead, Read};
use std::path::Path;

const FIX_DAMAGED: &str =
    "the file is damaged or cut short: save it again from TrackMate (File > Save) or copy it again";

/// The input with a running count of the newlines consumed, so that the line of
/// every element costs one pass over the file in total and no byte need be kept once
/// read.
struct Counted<R> {
    inner: R,
    /// Line of the next byte to be consumed.
    line: usize,
}

impl<R: BufRead> Read for Counted<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        let n = self.fill_buf()?.read(out)?;
        self.consume(n);
        Ok(n)
    }
}

impl<R: BufRead> BufRead for Counted<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        self.inner.fill_buf()
    }
    fn consume(&mut self, n: usize) {
        if n > 0 {
            // Filled already, so this does no I/O.
            if let Ok(b) = self.inner.fill_buf() {
                self.line += memchr::memchr_iter(b'\n', &b[..n.min(b.len())]).count();
            }
        }
        self.inner.consume(n);
    }
}

/// The event stream with the bookkeeping the error messages need.
struct Xml<'p, R> {
    reader: Reader<Counted<R>>,
    path: &'p Path,
    /// Name and line of every element still open, to name the element a truncated
    /// file ends inside.
    open: Vec<(String, usize)>,
    /// Whether plain runs may go through a learnt [`Shape`] (tests turn it off to
    /// check that it changes nothing).
    shapes: bool,
}

fn lossy(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn newlines(b: &[u8]) -> usize {
    memchr::memchr_iter(b'\n', b).count()
}

impl<'p, R: BufRead> Xml<'p, R> {
    fn new(inner: R, path: &'p Path) -> Self {
        let mut reader = Reader::from_reader(Counted { inner, line: 1 });
        reader.config_mut().check_end_names = true;
        Xml {
            reader,
            path,
            open: Vec::new(),
            shapes: true,
        }
    }

    /// Line of the next byte quick-xml will read.
    fn line_now(&self) -> usize {
        self.reader.get_ref().line
    }

    /// An error on line `line`; `what` names the element (and attribute).
    fn err(
        &self,
        line: usize,
        what: impl std::fmt::Display,
        problem: impl Into<String>,
        fix: impl Into<String>,
    ) -> Error {
        Error::bad_input(self.path, format!("line {line}, {what}"), problem, fix)
    }

    /// Read a run of sibling elements `<name .../>` straight from the input buffer,
    /// without quick-xml: a session holds a million spots and as many edges, and
    /// finding the end of each tag (quick-xml) and then its attributes (a second walk)
    /// went over every byte twice. The run ends at the first element that is not one,
    /// or is not in the plain form `<name key="value" .../>` (space-separated, no space
    /// around `=`), or runs past the bytes buffered, or that `sink` declines; that
    /// element is left to quick-xml and the careful path, which reads or refuses it
    /// with the usual message. Only called when quick-xml has just returned an event,
    /// so that it expects text or markup next, as it does after a self-closing element.
    fn run(&mut self, name: &[u8], sink: &mut impl Plain, shape: &mut Shape) {
        let learn = self.shapes;
        let src = self.reader.get_mut();
        let mut line = src.line;
        let Ok(rest) = src.fill_buf() else {
            // quick-xml meets the error again and reports it.
            return;
        };
        let (mut i, mut done, mut line_done) = (0usize, 0usize, line);
        loop {
            while let Some(c) = rest.get(i).filter(|c| c.is_ascii_whitespace()) {
                line += usize::from(*c == b'\n');
                i += 1;
            }
            let Some(after) = rest[i..]
                .strip_prefix(b"<")
                .and_then(|t| t.strip_prefix(name))
                .filter(|t| t.first().is_some_and(|c| c.is_ascii_whitespace()))
            else {
                break;
            };
            sink.reset();
            let (len, nl) = match shaped_tag(after, shape, sink) {
                // Newlines only between the values, as counted when learnt.
                Some((len, false)) => (len, shape.newlines),
                Some((len, true)) => (len, newlines(&after[..len])),
                None => {
                    sink.reset();
                    let Some(len) = plain_empty_tag(after, sink) else {
                        break;
                    };
                    if learn {
                        shape.learn(&after[..len], sink);
                    }
                    (len, newlines(&after[..len]))
                }
            };
            if !sink.commit(line) {
                break;
            }
            line += nl;
            i += 1 + name.len() + len;
            (done, line_done) = (i, line);
        }
        // Counted here already: consume without counting again.
        src.inner.consume(done);
        src.line = line_done;
    }

    /// The next event and the line of its first byte. End of input inside an element
    /// is an error here, so callers never see a truncated file as complete.
    fn next<'b>(&mut self, buf: &'b mut Vec<u8>) -> Result<(Event<'b>, usize)> {
        buf.clear();
        match self.reader.read_event_into(buf) {
            Ok(ev) => {
                // The event's bytes are consumed; its delimiters hold no newline.
                let line = self.line_now() - newlines(&ev);
                match &ev {
                    Event::Start(e) => self.open.push((lossy(e.name().as_ref()), line)),
                    Event::End(_) => {
                        self.open.pop();
                    }
                    Event::Eof => {
                        if let Some((name, opened)) = self.open.last() {
                            return Err(self.err(
                                line,
                                "end of file",
                                format!("the file ends inside <{name}> (opened on line {opened})"),
                                FIX_DAMAGED,
                            ));
                        }
                    }
                    _ => {}
                }
                Ok((ev, line))
            }
            Err(e) => {
                let what = match self.open.last() {
                    Some((name, _)) => format!("inside <{name}>"),
                    None => "before the root element".to_string(),
                };
                Err(self.err(
                    self.line_now(),
                    what,
                    format!("malformed XML ({e})"),
                    FIX_DAMAGED,
                ))
            }
        }
    }

    /// Call `f` on every attribute of `e`, the element on line `line`; a malformed
    /// attribute is an error naming the element.
    fn attrs(
        &self,
        e: &BytesStart,
        line: usize,
        mut f: impl FnMut(&Attribute) -> std::result::Result<(), String>,
    ) -> Result<()> {
        for a in e.attributes() {
            let res = match a {
                Ok(a) => f(&a),
                Err(err) => Err(format!("malformed attribute ({err})")),
            };
            if let Err(problem) = res {
                let name = lossy(e.name().as_ref());
                return Err(self.err(line, format!("<{name}>"), problem, FIX_DAMAGED));
            }
        }
        Ok(())
    }
}

/// A plain decimal (`-12.345`, at most 15 digits) by Clinger's fast path: the digits
/// as an integer below 2^53 and a power of ten below 1e23 are both exact in f64, so one
/// division gives the correctly rounded value, the same as `str::parse`, at a fraction
/// of its cost; anything else (exponents, long mantissas, spaces) goes to `str::parse`.
fn fast_decimal(v: &[u8]) -> Option<f64> {
    const POW10: [f64; 16] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    ];
    let (neg, d) = match v.first()? {
        b'-' => (true, &v[1..]),
        _ => (false, v),
    };
    if d.is_empty() || d.len() > 16 {
        return None;
    }
    let (mut m, mut digits, mut frac, mut dot) = (0u64, 0usize, 0usize, false);
    for &c in d {
        match c {
            b'0'..=b'9' => {
                m = m * 10 + u64::from(c - b'0');
                digits += 1;
                frac += usize::from(dot);
            }
            b'.' if !dot => dot = true,
            _ => return None,
        }
    }
    if digits == 0 || digits > 15 {
        return None;
    }
    let x = m as f64 / POW10[frac];
    Some(if neg { -x } else { x })
}

fn num(v: &[u8]) -> Option<f64> {
    if let Some(x) = fast_decimal(v) {
        return Some(x);
    }
    let v: f64 = std::str::from_utf8(v).ok()?.trim().parse().ok()?;
    v.is_finite().then_some(v)
}

fn int(v: &[u8]) -> Option<i64> {
    if let Some(d) = v.strip_prefix(b"-").or(Some(v)) {
        if !d.is_empty() && d.len() <= 18 && d.iter().all(u8::is_ascii_digit) {
            let n = d.iter().fold(0i64, |n, &c| n * 10 + i64::from(c - b'0'));
            return Some(if d.len() < v.len() { -n } else { n });
        }
    }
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
    read_trackmate_xml(bytes.as_ref(), path, opts)
}

/// [`parse_trackmate_xml`] on a stream: a file is read through one reused buffer, so a
/// session of a gigabyte neither waits to be read whole nor is held in memory.
pub(super) fn read_trackmate_xml<R: BufRead>(
    src: R,
    path: &Path,
    opts: &ReadOptions,
) -> Result<TrackSet> {
    read_xml(src, path, opts, true)
}

/// [`read_trackmate_xml`], with learnt shapes or without.
fn read_xml<R: BufRead>(
    mut src: R,
    path: &Path,
    opts: &ReadOptions,
    shapes: bool,
) -> Result<TrackSet> {
    if src
        .fill_buf()
        .map_err(|e| Error::io(path, e))?
        .starts_with(b"\xef\xbb\xbf")
    {
        src.consume(3);
    }
    stage("xml start");
    let mut xml = Xml::new(src, path);
    xml.shapes = shapes;
    let mut buf = Vec::new();
    loop {
        let (ev, off) = xml.next(&mut buf)?;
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
fn parse_simple<R: BufRead>(
    xml: &mut Xml<R>,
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
    let root_line = root_off;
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
    let mut buf = Vec::new();
    let mut raw: BTreeMap<i64, RawTrack> = BTreeMap::new();
    let mut pid: i64 = -1;
    // Depth below the root, and the depth of the open <particle> if any: detections
    // count only as direct children of a particle.
    let mut depth = 0usize;
    let mut particle_depth: Option<usize> = None;
    loop {
        let (ev, off) = xml.next(&mut buf)?;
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
                                    let line = off;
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
    /// Line of the element, for messages.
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

/// A `<Spot>` or `<Edge>` start tag that [`Xml::run`] left to the careful path.
struct Span<'b> {
    /// Line of the `<`.
    off: usize,
    /// The attribute text.
    attrs: &'b [u8],
    /// For a spot, the frame of its `SpotsInFrame`; for an edge, the index of its track.
    context: Option<i64>,
}

fn span<'b>(e: &'b BytesStart, line: usize, context: Option<i64>) -> Span<'b> {
    Span {
        off: line,
        attrs: e.attributes_raw(),
        context,
    }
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
fn read_spot(sp: &Span) -> std::result::Result<SessionSpot, (usize, String, String)> {
    let (mut id, mut x, mut y, mut t, mut frame) = (None, None, None, None, None);
    let mut found = 0;
    scan_attrs(sp.attrs, |k, v| {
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
        bad_line: if bad { sp.off } else { 0 },
    })
}

/// An `<Edge>` read from its span: (track index, source ID, target ID, offset).
type EdgeRec = (usize, i64, i64, usize);

fn read_edge(sp: &Span) -> std::result::Result<Option<EdgeRec>, (usize, String, String)> {
    let (mut s, mut g) = (None, None);
    scan_attrs(sp.attrs, |k, v| {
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

/// What [`Xml::run`] hands the attributes of each plain element to.
trait Plain {
    /// A new element begins.
    fn reset(&mut self);
    /// One attribute, the value raw (not unescaped); false declines the element.
    fn attr(&mut self, key: &[u8], value: &[u8]) -> bool;
    /// The element ended well, its `<` at byte `off`; false declines it.
    fn commit(&mut self, off: usize) -> bool;
    /// Whether [`Plain::attr`] does anything with `key`: for any other key it must
    /// return true and change nothing, so that [`shaped_tag`] may skip the call.
    fn wants(&self, key: &[u8]) -> bool;
}

/// The layout of the last plain tag read: everything but the attribute values, so
/// that the next tag, which TrackMate writes with the same attributes in the same
/// order and spacing, is checked by comparing those bytes eight at a time and
/// finding only the end of each value. Walking the ~27 names of a spot byte by byte
/// mispredicted a branch at every name and value end, and that was most of the scan.
#[derive(Default)]
struct Shape {
    /// The bytes between values: for each attribute the text from after the previous
    /// value's closing quote through its own opening quote, then the tail through `/>`.
    fixed: Vec<u8>,
    parts: Vec<ShapePart>,
    /// Where the tail starts in `fixed`.
    tail: usize,
    /// False until a tag has been learnt.
    known: bool,
    /// Newlines in `fixed`.
    newlines: usize,
}

struct ShapePart {
    /// This attribute's text in `fixed` (space, name, `=`, opening quote).
    chunk: std::ops::Range<usize>,
    /// Its name in `fixed`.
    key: std::ops::Range<usize>,
    quote: u8,
    /// Whether the sink reads it ([`Plain::wants`]).
    wanted: bool,
}

impl Shape {
    /// Learn the layout of `t`, a tag that [`plain_empty_tag`] has just read whole (so
    /// in the plain form, through its `/>`).
    fn learn(&mut self, t: &[u8], sink: &impl Plain) {
        self.fixed.clear();
        self.parts.clear();
        self.known = false;
        let (mut i, mut from) = (0usize, 0usize);
        loop {
            while t.get(i).is_some_and(u8::is_ascii_whitespace) {
                i += 1;
            }
            match t.get(i) {
                Some(b'/') => break,
                Some(_) => {}
                // Not a whole plain tag: leave the shape unknown.
                None => return,
            }
            let k = i;
            while t.get(i).is_some_and(|&c| !ENDS_NAME[usize::from(c)]) {
                i += 1;
            }
            let Some(&q) = t.get(i + 1) else { return };
            let base = self.fixed.len();
            self.fixed.extend_from_slice(&t[from..i + 2]);
            self.parts.push(ShapePart {
                chunk: base..self.fixed.len(),
                key: base + (k - from)..base + (i - from),
                quote: q,
                wanted: sink.wants(&t[k..i]),
            });
            let Some(len) = t[i + 2..].iter().position(|&c| c == q) else {
                return;
            };
            i += 2 + len + 1;
            from = i;
        }
        self.tail = self.fixed.len();
        self.fixed.extend_from_slice(&t[from..]);
        self.newlines = newlines(&self.fixed);
        self.known = true;
    }
}

/// Eight bytes of `s` from `i`, the first in the lowest byte, if there are eight.
#[inline(always)]
fn word(s: &[u8], i: usize) -> Option<u64> {
    let w: [u8; 8] = s.get(i..i.checked_add(8)?)?.try_into().ok()?;
    Some(u64::from_le_bytes(w))
}

/// Whether `s[i..]` starts with `c`, compared a word at a time (overlapping words
/// at the end) rather than through a call to `memcmp` for each 10-20 byte chunk.
#[inline(always)]
fn same_at(s: &[u8], i: usize, c: &[u8]) -> bool {
    let n = c.len();
    let Some(w) = i.checked_add(n).and_then(|e| s.get(i..e)) else {
        return false;
    };
    if n < 8 {
        return w == c;
    }
    let at = |b: &[u8], k: usize| word(b, k).unwrap_or(0);
    let (mut d, mut k) = (0u64, 0usize);
    while k + 8 < n {
        d |= at(w, k) ^ at(c, k);
        k += 8;
    }
    d |= at(w, n - 8) ^ at(c, n - 8);
    d == 0
}

/// The first `q` in `s` from `i`, eight bytes at a time (a value, a number of 5 to 12
/// bytes, is too short for memchr's set-up to pay): the classic zero-byte test on the
/// word xor `q` in every byte, whose lowest flagged byte is always a true match.
/// `nl` is left nonzero if a newline may be among the bytes passed over (the same
/// test, exact as to whether a word holds one; bytes past `q` in its word count too),
/// so that a tag's lines need not be counted in a second pass when it holds none.
#[inline(always)]
fn find_byte(s: &[u8], mut i: usize, q: u8, nl: &mut u64) -> Option<usize> {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGH: u64 = 0x8080_8080_8080_8080;
    let qq = ONES * u64::from(q);
    while let Some(w) = word(s, i) {
        let x = w ^ qq;
        let hit = x.wrapping_sub(ONES) & !x & HIGH;
        let y = w ^ (ONES * u64::from(b'\n'));
        *nl |= y.wrapping_sub(ONES) & !y & HIGH;
        if hit != 0 {
            return Some(i + (hit.trailing_zeros() / 8) as usize);
        }
        i += 8;
    }
    let k = s.get(i..)?.iter().position(|&c| c == q)?;
    *nl |= u64::from(s[i..i + k].contains(&b'\n'));
    Some(i + k)
}

/// The tag `s` (after the element name) read through `shape`, the layout of the
/// last one: the same length and the same calls to `sink` as [`plain_empty_tag`]
/// would make (a tag whose bytes between the values are those of a tag in the plain
/// form is itself in that form, with the same names), or None when the layout
/// differs, the tag runs past `s`, or `sink` declines; the caller then goes the
/// plain way, which reads or declines the tag itself. With the length comes whether
/// a value may hold a newline (else the tag's newlines are those of the layout).
#[inline]
fn shaped_tag(s: &[u8], shape: &Shape, sink: &mut impl Plain) -> Option<(usize, bool)> {
    if !shape.known {
        return None;
    }
    let (mut i, mut nl) = (0, 0u64);
    for p in &shape.parts {
        let c = &shape.fixed[p.chunk.clone()];
        if !same_at(s, i, c) {
            return None;
        }
        i += c.len();
        let e = find_byte(s, i, p.quote, &mut nl)?;
        if p.wanted && !sink.attr(&shape.fixed[p.key.clone()], &s[i..e]) {
            return None;
        }
        i = e + 1;
    }
    let tail = &shape.fixed[shape.tail..];
    same_at(s, i, tail).then_some((i + tail.len(), nl != 0))
}

/// Bytes that end an attribute name in the plain form: `=`, quotes, markup, spaces.
const ENDS_NAME: [bool; 256] = {
    let mut t = [false; 256];
    let ends = b"=\"'<>/ \t\r\n\x0c";
    let mut k = 0;
    while k < ends.len() {
        t[ends[k] as usize] = true;
        k += 1;
    }
    t
};

/// The attributes of a self-closing tag in the plain form `key="value" ... />`, `s`
/// starting after the element name: the length through `/>`, or None when the tag is
/// not in that form, is cut short, or `sink` declines it.
fn plain_empty_tag(s: &[u8], sink: &mut impl Plain) -> Option<usize> {
    let n = s.len();
    let mut i = 0;
    loop {
        let ws = i;
        while i < n && s[i].is_ascii_whitespace() {
            i += 1;
        }
        match *s.get(i)? {
            b'/' => return (s.get(i + 1) == Some(&b'>')).then_some(i + 2),
            _ if i == ws => return None,
            _ => {}
        }
        let k = i;
        while i < n && !ENDS_NAME[usize::from(s[i])] {
            i += 1;
        }
        if i == k || s.get(i) != Some(&b'=') {
            return None;
        }
        let q = *s.get(i + 1)?;
        if q != b'"' && q != b'\'' {
            return None;
        }
        // Values are short (a number): a plain loop beats memchr's setup.
        let v = i + 2;
        let mut e = v;
        while *s.get(e)? != q {
            e += 1;
        }
        if !sink.attr(&s[k..i], &s[v..e]) {
            return None;
        }
        i = e + 1;
    }
}

/// Spots read by [`Xml::run`], the same as [`read_spot`] reads them; a spot it would
/// refuse, or one with a feature written twice, is declined and left to it.
struct SpotSink {
    id: Option<i64>,
    x: Option<f64>,
    y: Option<f64>,
    t: Option<f64>,
    frame: Option<i64>,
    seen: u8,
    /// The frame of the enclosing `SpotsInFrame`.
    context: Option<i64>,
    out: Vec<SessionSpot>,
}

impl Plain for SpotSink {
    fn reset(&mut self) {
        (self.id, self.x, self.y, self.t, self.frame, self.seen) =
            (None, None, None, None, None, 0);
    }
    fn attr(&mut self, key: &[u8], v: &[u8]) -> bool {
        let bit = match key {
            b"ID" => {
                self.id = int(v);
                1
            }
            b"POSITION_X" => {
                self.x = num(v);
                2
            }
            b"POSITION_Y" => {
                self.y = num(v);
                4
            }
            b"POSITION_T" => {
                self.t = num(v);
                8
            }
            b"FRAME" => {
                self.frame = int(v);
                16
            }
            _ => return true,
        };
        let fresh = self.seen & bit == 0;
        self.seen |= bit;
        fresh
    }
    fn wants(&self, key: &[u8]) -> bool {
        matches!(
            key,
            b"ID" | b"POSITION_X" | b"POSITION_Y" | b"POSITION_T" | b"FRAME"
        )
    }
    fn commit(&mut self, off: usize) -> bool {
        let Some(id) = self.id else {
            return false;
        };
        let frame = self.frame.or(self.context);
        let bad = self.x.is_none() || self.y.is_none() || (frame.is_none() && self.t.is_none());
        self.out.push(SessionSpot {
            id,
            frame,
            t: self.t,
            x: self.x.unwrap_or(f64::NAN),
            y: self.y.unwrap_or(f64::NAN),
            off,
            bad_line: if bad { off } else { 0 },
        });
        true
    }
}

/// Edges read by [`Xml::run`], the same as [`read_edge`] reads them.
struct EdgeSink {
    s: Option<i64>,
    g: Option<i64>,
    seen: u8,
    /// Index of the enclosing track.
    track: Option<i64>,
    out: Vec<EdgeRec>,
}

impl Plain for EdgeSink {
    fn reset(&mut self) {
        (self.s, self.g, self.seen) = (None, None, 0);
    }
    fn attr(&mut self, key: &[u8], v: &[u8]) -> bool {
        let bit = match key {
            b"SPOT_SOURCE_ID" => {
                self.s = int(v);
                1
            }
            b"SPOT_TARGET_ID" => {
                self.g = int(v);
                2
            }
            _ => return true,
        };
        let fresh = self.seen & bit == 0;
        self.seen |= bit;
        fresh
    }
    fn wants(&self, key: &[u8]) -> bool {
        matches!(key, b"SPOT_SOURCE_ID" | b"SPOT_TARGET_ID")
    }
    fn commit(&mut self, off: usize) -> bool {
        match (self.s, self.g, self.track) {
            (Some(s), Some(g), Some(t)) => {
                self.out.push((t as usize, s, g, off));
                true
            }
            _ => false,
        }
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
fn parse_session<R: BufRead>(xml: &mut Xml<R>, opts: &ReadOptions) -> Result<TrackSet> {
    let path = xml.path;
    let mut buf = Vec::new();
    let mut kinds = vec![Kind::TrackMate];
    let mut model: Option<(Option<String>, Option<String>, usize)> = None;
    let mut seen_spots = false;
    let mut seen_tracks = false;
    let mut tracks: Vec<SessionTrack> = Vec::new();
    let mut filtered: Option<Vec<i64>> = None;
    let mut image_dt: Option<(Option<String>, usize)> = None;
    let mut frame_here: Option<i64> = None;
    let mut spot_sink = SpotSink {
        id: None,
        x: None,
        y: None,
        t: None,
        frame: None,
        seen: 0,
        context: None,
        out: Vec::new(),
    };
    let mut edge_sink = EdgeSink {
        s: None,
        g: None,
        seen: 0,
        track: None,
        out: Vec::new(),
    };
    let (mut spot_shape, mut edge_shape) = (Shape::default(), Shape::default());
    loop {
        // Runs of plain spots and edges (nearly the whole file) bypass quick-xml.
        match kinds.last() {
            Some(&k @ (Kind::SpotsInFrame | Kind::AllSpots)) => {
                spot_sink.context = (k == Kind::SpotsInFrame).then_some(frame_here).flatten();
                xml.run(b"Spot", &mut spot_sink, &mut spot_shape);
            }
            Some(Kind::Track) => {
                edge_sink.track = tracks.len().checked_sub(1).map(|t| t as i64);
                xml.run(b"Edge", &mut edge_sink, &mut edge_shape);
            }
            _ => {}
        }
        let (ev, off) = xml.next(&mut buf)?;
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
                        match read_spot(&span(e, off, frame)) {
                            Ok(s) => spot_sink.out.push(s),
                            Err((o, what, problem)) => {
                                return Err(xml.err(o, what, problem, FIX_DAMAGED))
                            }
                        }
                        Kind::Other
                    }
                    (Kind::Model, b"AllTracks") => {
                        stage("scan spots");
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
                        match read_edge(&span(e, off, track)) {
                            Ok(e) => edge_sink.out.extend(e),
                            Err((o, what, problem)) => {
                                return Err(xml.err(o, what, problem, FIX_DAMAGED))
                            }
                        }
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
    stage("scan edges + rest");
    let mut spots = spot_sink.out;
    let edges = edge_sink.out;
    for (k, e) in edges.iter().enumerate() {
        let r = &mut tracks[e.0].edges;
        if r.start == r.end {
            *r = k..k + 1;
        } else {
            r.end = k + 1;
        }
    }
    let end = xml.line_now();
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
    let model_line = model_off;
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
                let line = off;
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

    stage("edge ranges, units");
    // Spots by ID.
    spots.sort_unstable_by_key(|s| s.id);
    if let Some(w) = spots.windows(2).find(|w| w[0].id == w[1].id) {
        let (id, a, b) = (w[0].id, w[0].off.min(w[1].off), w[0].off.max(w[1].off));
        let first = a;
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

    stage("sort spots by id, table");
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

    stage("tracks filtered");
    // Edges to spot indices, the earlier spot first, one track a task (results in
    // track order, so the thread count changes nothing): a link to a spot not in
    // <AllSpots> or to itself ends that track's list and is reported below, after the
    // spots its earlier edges share with other tracks, as a serial walk would.
    use rayon::prelude::*;
    const NONE: u32 = u32::MAX;
    let n = spots.len();
    // A spot's place in time (then its ID, whose order is the index's: the spots are
    // sorted by ID), kept apart from the spots: a track's spots lie a track count
    // apart in ID, so every look-up is a cache miss, and a miss in 8 bytes a spot
    // costs less than in the 72 of a whole spot.
    let when: Vec<f64> = spots
        .iter()
        .map(|s| s.frame.map(|f| f as f64).or(s.t).unwrap_or(0.0))
        .collect();
    let key = |i: usize| (when[i], i);
    type Broken = Option<(usize, String, String)>;
    let mut resolved: Vec<(Vec<(u32, u32)>, Broken)> = tracks
        .par_iter()
        .map(|tr| {
            let mut es = Vec::with_capacity(tr.edges.len());
            for &(_, s, g, off) in &edges[tr.edges.clone()] {
                let (Some(mut a), Some(mut b)) = (find(s), find(g)) else {
                    let (which, id) = if find(s).is_none() {
                        ("SPOT_SOURCE_ID", s)
                    } else {
                        ("SPOT_TARGET_ID", g)
                    };
                    let problem = format!(
                        "track {} links spot ID {id}, which <AllSpots> does not hold",
                        tr.id
                    );
                    return (
                        es,
                        Some((off, format!("<Edge> attribute {which}"), problem)),
                    );
                };
                if a == b {
                    let problem = format!("track {} links spot ID {s} to itself", tr.id);
                    return (es, Some((off, "<Edge>".to_string(), problem)));
                }
                if key(a) > key(b) {
                    std::mem::swap(&mut a, &mut b);
                }
                es.push((a as u32, b as u32));
            }
            (es, None)
        })
        .collect();
    stage("resolve edges (par)");

    // Each spot on one track only, checked in file order so that the first conflict
    // is the one named. A track's spots are listed as first met, and its edges
    // rewritten to places in that list: every edge at a spot is then in the spot's
    // track, whose own edges give its successor and predecessor counts.
    #[derive(Clone, Copy)]
    struct Node {
        owner: u32,
        local: u32,
    }
    let mut node = vec![
        Node {
            owner: NONE,
            local: 0,
        };
        n
    ];
    let mut members: Vec<Vec<u32>> = Vec::with_capacity(tracks.len());
    for (ti, (tr, (es, broken))) in tracks.iter().zip(resolved.iter_mut()).enumerate() {
        let mut m = Vec::with_capacity(es.len() + 1);
        for (k, e) in es.iter_mut().enumerate() {
            let mut local = [0u32; 2];
            for (l, i) in local.iter_mut().zip([e.0, e.1]) {
                let nd = &mut node[i as usize];
                if nd.owner == NONE {
                    nd.owner = ti as u32;
                    nd.local = m.len() as u32;
                    m.push(i);
                } else if nd.owner != ti as u32 {
                    let other = tracks[nd.owner as usize].id;
                    return Err(xml.err(
                        edges[tr.edges.start + k].3,
                        "<Edge>",
                        format!(
                            "spot ID {} is on tracks {other} and {}",
                            spots[i as usize].id, tr.id
                        ),
                        FIX_DAMAGED,
                    ));
                }
                *l = nd.local;
            }
            *e = (local[0], local[1]);
        }
        if let Some((off, what, problem)) = broken {
            return Err(xml.err(*off, what, problem.clone(), FIX_DAMAGED));
        }
        members.push(m);
    }
    drop(node);

    stage("owners, degrees (serial)");
    // Cut at branch points: keep an edge only where its source has one successor and
    // its target one predecessor; what remains are paths, walked from their heads.
    // One track a task again, on its own spots only (indexed by their place in its
    // list); the pieces are numbered afterwards in track order.
    struct Cut {
        pieces: Vec<RawTrack>,
        branch_points: usize,
        n_members: usize,
    }
    let cuts: Vec<Cut> = tracks
        .par_iter()
        .zip(resolved.par_iter())
        .zip(members.par_iter())
        .map(|((tr, (es, _)), m)| {
            let ml = m.len();
            let (mut outdeg, mut indeg) = (vec![0u32; ml], vec![0u32; ml]);
            for &(a, b) in es {
                outdeg[a as usize] += 1;
                indeg[b as usize] += 1;
            }
            let mut next = vec![NONE; ml];
            let mut has_prev = vec![false; ml];
            let mut visited = vec![false; ml];
            for &(a, b) in es {
                if outdeg[a as usize] == 1 && indeg[b as usize] == 1 {
                    next[a as usize] = b;
                    has_prev[b as usize] = true;
                }
            }
            let branch_points = (0..ml).filter(|&l| outdeg[l] > 1 || indeg[l] > 1).count();
            // Heads first (earliest first); then anything left, which only a cycle of
            // same-frame spots could leave. Spots differ in (time, ID), so the order
            // sorted to does not depend on the order listed.
            let by_key = |x: &u32, y: &u32| {
                key(m[*x as usize] as usize)
                    .partial_cmp(&key(m[*y as usize] as usize))
                    .unwrap_or(std::cmp::Ordering::Equal)
            };
            let mut starts: Vec<u32> = (0..ml as u32).filter(|&l| !has_prev[l as usize]).collect();
            if starts.len() > 1 {
                starts.sort_by(by_key);
            }
            let mut pieces: Vec<Vec<u32>> = Vec::new();
            let mut walked = 0usize;
            let mut walk = |h: u32, pieces: &mut Vec<Vec<u32>>, walked: &mut usize| {
                if visited[h as usize] {
                    return;
                }
                let mut piece = Vec::new();
                let mut i = h;
                loop {
                    visited[i as usize] = true;
                    piece.push(i);
                    let nx = next[i as usize];
                    if nx == NONE || visited[nx as usize] {
                        break;
                    }
                    i = nx;
                }
                *walked += piece.len();
                pieces.push(piece);
            };
            for &h in &starts {
                walk(h, &mut pieces, &mut walked);
            }
            if walked < ml {
                let mut rest: Vec<u32> = (0..ml as u32).collect();
                rest.sort_by(by_key);
                for h in rest {
                    walk(h, &mut pieces, &mut walked);
                }
            }
            let k = pieces.len();
            let pieces = pieces
                .into_iter()
                .enumerate()
                .map(|(j, piece)| {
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
                    rt.spots.reserve(piece.len());
                    for l in piece {
                        let s = &spots[m[l as usize] as usize];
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
                    rt
                })
                .collect();
            Cut {
                pieces,
                branch_points,
                n_members: ml,
            }
        })
        .collect();
    stage("cuts (par)");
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
    for (tr, cut) in tracks.iter().zip(cuts) {
        on_tracks += cut.n_members;
        let k = cut.pieces.len();
        if k > 1 {
            n_branching += 1;
            n_pieces += k;
            n_branch_points += cut.branch_points;
        }
        for (j, rt) in cut.pieces.into_iter().enumerate() {
            let id = if j == 0 {
                tr.id
            } else {
                let id = next_id;
                next_id = next_id.saturating_add(1);
                id
            };
            raw.insert(id, rt);
        }
    }
    stage("pieces numbered");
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::synth;
    use rand::{Rng, SeedableRng};

    #[test]
    fn fast_numbers_equal_the_standard_parse() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut checked = 0;
        for _ in 0..200_000 {
            let digits: usize = rng.gen_range(1..=17);
            let m: u64 = rng.gen_range(0..10u64.pow(digits.min(17) as u32));
            let s = format!("{m:0digits$}");
            let dot = rng.gen_range(0..=digits);
            let sign = if rng.gen_bool(0.5) { "-" } else { "" };
            let v = format!("{sign}{}.{}", &s[..dot], &s[dot..]);
            let want: Option<f64> = v.parse().ok();
            assert_eq!(
                num(v.as_bytes()).map(f64::to_bits),
                want.map(f64::to_bits),
                "{v}"
            );
            checked += usize::from(fast_decimal(v.as_bytes()).is_some());
        }
        // Most of them went by the fast path.
        assert!(checked > 100_000, "{checked}");
        for v in [
            "", "-", ".", "1.2.3", "1e3", " 7", "+2", "inf", "NaN", "5.", ".5", "-0",
        ] {
            let want = v.trim().parse::<f64>().ok().filter(|x| x.is_finite());
            assert_eq!(
                num(v.as_bytes()).map(f64::to_bits),
                want.map(f64::to_bits),
                "{v:?}"
            );
        }
        for v in [
            "0",
            "-12",
            "123456789012345678",
            "1234567890123456789",
            "-",
            "3.0",
            " 4 ",
            "x",
        ] {
            let s = v.trim();
            let want = s.parse::<i64>().ok().or_else(|| {
                let f: f64 = s.parse().ok()?;
                (f.fract() == 0.0 && f.abs() < 9e15).then_some(f as i64)
            });
            assert_eq!(int(v.as_bytes()), want, "{v:?}");
        }
    }

    /// The same spots in the plain form (read by `Xml::run`) and with the spacing only
    /// quick-xml's path accepts read alike.
    #[test]
    fn plain_and_careful_paths_read_the_same() {
        let spot = |id: usize, f: usize, eq: &str| {
            format!(
                "<Spot ID{eq}\"{id}\" name{eq}\"ID{id}\" POSITION_X{eq}\"{}.25\" POSITION_Y{eq}'{}' FRAME{eq}\"{f}\" POSITION_T{eq}\"{}.5\" />\n",
                id * 3,
                f,
                f
            )
        };
        let doc = |eq_spot: &dyn Fn(usize) -> &'static str, eq_edge: &str| {
            let mut s =
                String::from("<TrackMate><Model spatialunits=\"mm\" timeunits=\"sec\"><AllSpots>");
            for f in 0..6 {
                s.push_str(&format!("<SpotsInFrame frame=\"{f}\">\n"));
                s.push_str(&spot(f, f, eq_spot(f)));
                s.push_str("</SpotsInFrame>");
            }
            s.push_str("</AllSpots><AllTracks><Track name=\"T\" TRACK_ID=\"0\">");
            for f in 1..6 {
                s.push_str(&format!(
                    "<Edge SPOT_SOURCE_ID{eq_edge}\"{}\" SPOT_TARGET_ID=\"{f}\"/> ",
                    f - 1
                ));
            }
            s.push_str("</Track></AllTracks></Model><Settings><ImageData timeinterval=\"1\"/></Settings></TrackMate>");
            s
        };
        let p = Path::new("p.xml");
        let o = ReadOptions::default();
        let plain = parse_trackmate_xml(doc(&|_| "=", "="), p, &o).unwrap();
        let mixed =
            parse_trackmate_xml(doc(&|f| if f % 2 == 1 { " = " } else { "=" }, " ="), p, &o)
                .unwrap();
        assert_eq!(plain.tracks, mixed.tracks);
        assert_eq!(
            plain.tracks[0].segments[0].x,
            vec![0.25, 3.25, 6.25, 9.25, 12.25, 15.25]
        );
        assert_eq!(plain.dt, 1.0);
    }

    /// A stream read through buffers of any size (elements cut at every place) gives
    /// the tracks, warnings and error lines of the whole file in one slice.
    #[test]
    fn buffer_boundaries_change_nothing() {
        let p = synth::SynthParams {
            alpha: 2.0,
            lambda: 0.5,
            speed: 3.0,
            rot_noise: 0.1,
            trans_noise: 0.0,
            pos_noise: 0.001,
            fps: 30.0,
            duration: 1.0,
        };
        let mut xml = Vec::new();
        synth::write_trackmate_session_xml(&mut xml, &synth::simulate_tracks(&p, 3, 2), p.fps)
            .unwrap();
        let text = String::from_utf8(xml).unwrap();
        // One spot without X (a warning with its line), one with a spaced '='.
        let good = text.replacen("POSITION_X=\"", "POSITION_W=\"", 1).replacen(
            " FRAME=\"",
            " FRAME = \"",
            7,
        );
        let bad = good.replacen("SPOT_TARGET_ID=\"", "SPOT_TARGET_ID=\"x", 5);
        let path = Path::new("b.xml");
        let o = ReadOptions::default();
        let whole = parse_trackmate_xml(&good, path, &o).unwrap();
        let whole_err = parse_trackmate_xml(&bad, path, &o).unwrap_err().to_string();
        assert!(
            whole_err.contains("<Edge> attribute SPOT_TARGET_ID"),
            "{whole_err}"
        );
        assert!(
            whole
                .tracks
                .iter()
                .any(|t| t.warnings.iter().any(|w| w.contains("<Spot ID="))),
            "{:?}",
            whole.tracks[0].warnings
        );
        for cap in [1, 7, 64, 333, 4096] {
            let r = std::io::BufReader::with_capacity(cap, good.as_bytes());
            let ts = read_trackmate_xml(r, path, &o).unwrap();
            assert_eq!(ts.tracks, whole.tracks, "capacity {cap}");
            assert_eq!(ts.warnings, whole.warnings, "capacity {cap}");
            let r = std::io::BufReader::with_capacity(cap, bad.as_bytes());
            let e = read_trackmate_xml(r, path, &o).unwrap_err().to_string();
            assert_eq!(e, whole_err, "capacity {cap}");
        }
    }

    fn spot_sink() -> SpotSink {
        SpotSink {
            id: None,
            x: None,
            y: None,
            t: None,
            frame: None,
            seen: 0,
            context: None,
            out: Vec::new(),
        }
    }

    /// What a sink holds after one tag, to compare the two ways of reading it.
    fn state(s: &SpotSink) -> (Option<i64>, [Option<u64>; 3], Option<i64>, u8) {
        let b = |v: Option<f64>| v.map(f64::to_bits);
        (s.id, [b(s.x), b(s.y), b(s.t)], s.frame, s.seen)
    }

    /// A tag read through the layout learnt from another gives what the plain path
    /// gives (length, values, declines), on tags changed at random from the learnt
    /// one: values of other lengths or holding the other quote, `>`, `&amp;` or a
    /// newline, spacing and newlines between attributes, single quotes, another
    /// order, a missing or repeated attribute, a cut; and the layout is used when
    /// only values changed.
    #[test]
    fn shaped_tags_read_as_the_plain_path() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let attrs = |rng: &mut rand_chacha::ChaCha8Rng| -> Vec<(String, String)> {
            let mut v: Vec<(String, String)> = vec![
                ("ID".into(), rng.gen_range(0..100_000).to_string()),
                ("name".into(), format!("ID{}", rng.gen_range(0..99))),
                ("QUALITY".into(), "38.215".into()),
                ("POSITION_T".into(), format!("{:.9}", rng.gen::<f64>())),
                ("FRAME".into(), rng.gen_range(0..5000).to_string()),
                ("SNR_CH1".into(), "2.874".into()),
                (
                    "POSITION_X".into(),
                    format!("{:.9}", rng.gen_range(-1.0..1.0)),
                ),
                (
                    "POSITION_Y".into(),
                    format!("{:.1}", rng.gen_range(-1e3..1e3)),
                ),
                ("POSITION_Z".into(), "0.0".into()),
            ];
            for (_, val) in v.iter_mut() {
                match rng.gen_range(0..30) {
                    0 => val.push('\''),
                    1 => val.push('>'),
                    2 => *val = format!("&amp;{val}"),
                    3 => val.push('\n'),
                    4 => val.clear(),
                    5 => *val = "1e3".into(),
                    _ => {}
                }
            }
            v
        };
        let render = |v: &[(String, String)], rng: &mut rand_chacha::ChaCha8Rng, odd: bool| {
            let mut t = String::new();
            for (k, val) in v {
                let sep = if odd && rng.gen_bool(0.1) {
                    "\n   "
                } else {
                    " "
                };
                let q = if odd && rng.gen_bool(0.05) { '\'' } else { '"' };
                let val = if q == '"' {
                    val.replace('"', "")
                } else {
                    val.replace('\'', "")
                };
                t.push_str(&format!("{sep}{k}={q}{val}{q}"));
            }
            t.push_str(if odd && rng.gen_bool(0.2) {
                "/>"
            } else {
                " />"
            });
            t
        };
        let (mut via_shape, mut tags) = (0usize, 0usize);
        for _ in 0..3000 {
            let odd = rng.gen_bool(0.2);
            let first = render(&attrs(&mut rng), &mut rng, odd);
            let mut sink = spot_sink();
            let Some(len) = plain_empty_tag(first.as_bytes(), &mut sink) else {
                continue;
            };
            let mut shape = Shape::default();
            shape.learn(&first.as_bytes()[..len], &sink);
            assert!(shape.known, "{first}");
            for _ in 0..10 {
                let mut v = attrs(&mut rng);
                match rng.gen_range(0..12) {
                    0 => {
                        let j = rng.gen_range(1..v.len());
                        v.swap(0, j);
                    }
                    1 => {
                        v.remove(rng.gen_range(0..v.len()));
                    }
                    2 => {
                        let k = rng.gen_range(0..v.len());
                        v.insert(rng.gen_range(0..v.len()), v[k].clone());
                    }
                    _ => {}
                }
                let odd = rng.gen_bool(0.3);
                let mut t = render(&v, &mut rng, odd);
                if rng.gen_bool(0.1) {
                    t.truncate(rng.gen_range(0..t.len()));
                }
                let (mut a, mut b) = (spot_sink(), spot_sink());
                let want = plain_empty_tag(t.as_bytes(), &mut a);
                let got = shaped_tag(t.as_bytes(), &shape, &mut b);
                tags += 1;
                if let Some((len, nl)) = got {
                    via_shape += 1;
                    assert_eq!(Some(len), want, "{first}\n{t}");
                    if !nl {
                        assert_eq!(newlines(&t.as_bytes()[..len]), shape.newlines, "{t}");
                    }
                    assert_eq!(state(&a), state(&b), "{first}\n{t}");
                }
            }
        }
        // Most tags of the learnt layout went through it.
        assert!(via_shape > tags / 5, "{via_shape} of {tags}");
    }

    /// A session with what the plain scan must leave to quick-xml or read as it
    /// would (spots spaced oddly, without X, with entities, single quotes, another
    /// attribute order, a newline inside a tag; a branching track) reads the same
    /// with and without learnt shapes, through buffers of several sizes and on 1 and
    /// 2 threads; so do damaged copies of it, to the line of their errors.
    #[test]
    fn shapes_and_threads_change_nothing() {
        let p = synth::SynthParams {
            alpha: 2.0,
            lambda: 0.5,
            speed: 3.0,
            rot_noise: 0.1,
            trans_noise: 0.0,
            pos_noise: 0.001,
            fps: 30.0,
            duration: 1.0,
        };
        let mut xml = Vec::new();
        synth::write_trackmate_session_xml(&mut xml, &synth::simulate_tracks(&p, 4, 5), p.fps)
            .unwrap();
        let text = String::from_utf8(xml).unwrap();
        // Track 0 (spots 0, 4, 8, ...) gains a second successor for spot 0: a split.
        let k = text.find("<Edge ").unwrap();
        let good = format!(
            "{}<Edge SPOT_SOURCE_ID=\"0\" SPOT_TARGET_ID=\"8\" />\n        {}",
            &text[..k],
            &text[k..]
        )
        .replacen("POSITION_X=\"", "POSITION_W=\"", 3)
        .replacen(" FRAME=\"", " FRAME = \"", 20)
        .replacen("name=\"ID5\"", "name='a &amp; &quot;b&quot;'", 1)
        .replacen("name=\"ID9\"", "name=\"x\"\n        ", 1)
        .replacen("name=\"ID11\"", "name=\"x\"\t", 1)
        .replacen(
            "<Spot ID=\"17\" name=\"ID17\"",
            "<Spot name=\"ID17\" POSITION_Y=\"0.5\" ID='17'",
            1,
        );
        let bad_edge = good.replacen("SPOT_TARGET_ID=\"", "SPOT_TARGET_ID=\"x", 9);
        let k = good.rfind("<Spot ID=\"").unwrap();
        let bad_spot = format!("{}<Spot ID=\"q{}", &good[..k], &good[k + 10..]);
        let k2 = good.find("<Spot ID=\"40\"").unwrap();
        let no_id = format!("{}<Spot I=\"40\"{}", &good[..k2], &good[k2 + 13..]);
        let cut = good[..good.find("<AllTracks").unwrap() - 300].to_string();
        let twice = good.replacen("SPOT_SOURCE_ID=\"1\"", "SPOT_SOURCE_ID=\"0\"", 1);
        let path = Path::new("s.xml");
        let o = ReadOptions::default();
        let pools: Vec<rayon::ThreadPool> = [1, 2]
            .iter()
            .map(|&n| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .unwrap()
            })
            .collect();
        let read = |t: &str, shapes: bool, cap: Option<usize>, pool: &rayon::ThreadPool| {
            pool.install(|| match cap {
                None => read_xml(t.as_bytes(), path, &o, shapes),
                Some(c) => read_xml(
                    std::io::BufReader::with_capacity(c, t.as_bytes()),
                    path,
                    &o,
                    shapes,
                ),
            })
        };
        let base = read(&good, false, None, &pools[0]).unwrap();
        assert!(
            base.warnings.iter().any(|w| w.contains("branching")),
            "{:?}",
            base.warnings
        );
        assert!(
            base.tracks
                .iter()
                .any(|t| t.warnings.iter().any(|w| w.contains("<Spot ID="))),
            "{:?}",
            base.tracks
        );
        let errs: Vec<String> = [&bad_edge, &bad_spot, &no_id, &cut, &twice]
            .iter()
            .map(|t| read(t, false, None, &pools[0]).unwrap_err().to_string())
            .collect();
        assert!(
            errs[0].contains("<Edge> attribute SPOT_TARGET_ID"),
            "{}",
            errs[0]
        );
        assert!(errs[1].contains("<Spot> attribute ID"), "{}", errs[1]);
        assert!(errs[2].contains("<Spot> attribute ID"), "{}", errs[2]);
        assert!(
            errs[3].contains("malformed XML") || errs[3].contains("ends inside"),
            "{}",
            errs[3]
        );
        for shapes in [false, true] {
            for (pool, threads) in pools.iter().zip([1, 2]) {
                for cap in [None, Some(333), Some(4096)] {
                    let at = format!("shapes {shapes}, {threads} threads, buffer {cap:?}");
                    let ts = read(&good, shapes, cap, pool).unwrap();
                    assert_eq!(ts.tracks, base.tracks, "{at}");
                    assert_eq!(ts.warnings, base.warnings, "{at}");
                    assert_eq!(ts.dt.to_bits(), base.dt.to_bits(), "{at}");
                    for (t, e) in [&bad_edge, &bad_spot, &no_id, &cut, &twice]
                        .iter()
                        .zip(&errs)
                    {
                        assert_eq!(
                            &read(t, shapes, cap, pool).unwrap_err().to_string(),
                            e,
                            "{at}"
                        );
                    }
                }
            }
        }
    }
}

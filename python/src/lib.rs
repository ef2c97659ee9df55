//! The native half of the Python package `tanglekit` (python/tanglekit/ re-exports it).
//!
//! Every function here is a thin layer over the library, so that a notebook and the CLI
//! give the same numbers to the last bit: the CLI's option handling is repeated, not
//! re-invented. Heavy work runs with the GIL released (`Python::detach`, the name
//! pyo3 >= 0.26 gives to `allow_threads`) so other Python threads keep running, and
//! every library error becomes a Python exception carrying its `Display` text, which
//! names the file, the place and the fix.

use nalgebra::Matrix4;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tanglekit::analysis::{self, AnalyzeOptions, RadiusRange};
use tanglekit::gait::{self, tracks::ReadOptions, tracks::TrackSet, FitOptions, Methods};
use tanglekit::geometry::correlation::{CorrelationBin, CorrelationOptions};
use tanglekit::meanfield::{self, Lattice, Obstacles, Settings};
use tanglekit::reconstruct::{self, CentrelineOptions, LabelVolume, ReconstructOptions};
use tanglekit::{topology, Tangle, Units, Worm, P3};

create_exception!(
    _tanglekit,
    TanglekitError,
    PyValueError,
    "Raised when tanglekit rejects an input; the message names the file (or argument), the place in it and the fix."
);

/// Library errors as Python exceptions: the OS's refusals stay `OSError` so that
/// `except OSError` works as usual, everything else is a `TanglekitError` (a
/// `ValueError`). Both carry the library's own message.
fn to_py(e: tanglekit::Error) -> PyErr {
    match e {
        tanglekit::Error::Io { .. } => PyOSError::new_err(e.to_string()),
        other => TanglekitError::new_err(other.to_string()),
    }
}

fn invalid(msg: impl Into<String>) -> PyErr {
    TanglekitError::new_err(msg.into())
}

/// Any array-like of shape (n, 3) as points; `what` names it in errors, since a
/// notebook user passes many arrays and needs to know which one was wrong.
fn points_from(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<P3>> {
    let np = py.import("numpy")?;
    let arr = np
        .call_method1("ascontiguousarray", (obj, "float64"))
        .map_err(|e| invalid(format!("{what}: cannot be read as a float array ({e})")))?;
    let arr = arr
        .cast_into::<PyArray2<f64>>()
        .map_err(|_| invalid(format!("{what}: expected a 2-D array of shape (n, 3)")))?;
    let shape = arr.shape();
    if shape[1] != 3 {
        return Err(invalid(format!(
            "{what}: shape ({}, {}) is not (n, 3); pass one row x, y, z per point",
            shape[0], shape[1]
        )));
    }
    let ro = arr.readonly();
    let s = ro.as_slice()?;
    Ok(s.chunks_exact(3)
        .map(|c| P3::new(c[0], c[1], c[2]))
        .collect())
}

fn curves_from(py: Python<'_>, curves: &Bound<'_, PyAny>) -> PyResult<Vec<Vec<P3>>> {
    let mut out = Vec::new();
    for (i, c) in curves.try_iter()?.enumerate() {
        out.push(points_from(py, &c?, &format!("curves[{i}]"))?);
    }
    Ok(out)
}

// Tangle.curves lends a worm's points to numpy as an (n, 3) f64 block.
const _: () = assert!(std::mem::size_of::<P3>() == 3 * std::mem::size_of::<f64>());
const _: () = assert!(std::mem::align_of::<P3>() == std::mem::align_of::<f64>());

fn points_to<'py>(py: Python<'py>, pts: &[P3]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    PyArray1::from_vec(py, flat)
        .reshape([pts.len(), 3])
        .expect("n x 3 elements reshape to (n, 3)")
}

fn matrix_to<'py>(py: Python<'py>, m: numpy::ndarray::Array2<f64>) -> Bound<'py, PyArray2<f64>> {
    numpy::PyArray2::from_owned_array(py, m)
}

/// serde_json values as Python objects, through the `json` module so that the
/// numbers are exactly those `analysis.json` holds.
fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(|e| invalid(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A set of worm centrelines with one radius and one length unit.
///
/// Build one with `Tangle.from_curves` or `read_tangle`; analysis, writing and the
/// other stages take it as it is, so a tangle read in Python is the tangle the CLI sees.
#[pyclass(module = "tanglekit", name = "Tangle", frozen)]
pub struct PyTangle {
    inner: Arc<Tangle>,
}

#[pymethods]
impl PyTangle {
    /// Make a tangle from a list of (n_i, 3) arrays, one per worm, in order along the worm.
    ///
    /// `worm_radius` is the tube radius h in `units` (None when unknown: `analyze`
    /// then asks for it). The geometry is checked as every file reader checks it, so
    /// a bad curve is rejected here rather than deep inside a later stage.
    #[staticmethod]
    #[pyo3(signature = (curves, worm_radius, units = "mm"))]
    fn from_curves(
        py: Python<'_>,
        curves: &Bound<'_, PyAny>,
        worm_radius: Option<f64>,
        units: &str,
    ) -> PyResult<Self> {
        let worms = curves_from(py, curves)?
            .into_iter()
            .enumerate()
            .map(|(i, p)| Worm::new(i, p))
            .collect();
        let t = Tangle::new(worms, worm_radius, Units::from(units))
            .map_err(|e| to_py(e.in_file(Path::new("Tangle.from_curves"))))?;
        Ok(PyTangle { inner: Arc::new(t) })
    }

    /// The centrelines as a list of (n_i, 3) float64 arrays: read-only views of the
    /// tangle's own memory (no copy; the tangle is immutable, so a change would have to
    /// go through `Tangle.from_curves`). `np.array(c)` gives a writable copy.
    #[getter]
    fn curves<'py>(slf: &Bound<'py, Self>) -> PyResult<Vec<Bound<'py, PyArray2<f64>>>> {
        let py = slf.py();
        let kw = PyDict::new(py);
        kw.set_item("write", false)?;
        let tangle = &slf.get().inner;
        tangle
            .worms()
            .iter()
            .map(|w| {
                // SAFETY: a Point3<f64> is three contiguous f64 (nalgebra's repr(C)
                // array storage), so a worm's points are an (n, 3) C-order block. The
                // tangle behind the frozen PyTangle's Arc is never mutated or moved
                // while the PyTangle lives, and the array keeps `slf` alive as its base.
                let view = unsafe {
                    numpy::ndarray::ArrayView2::from_shape_ptr(
                        (w.points.len(), 3),
                        w.points.as_ptr() as *const f64,
                    )
                };
                let a = unsafe { PyArray2::borrow_from_array(&view, slf.clone().into_any()) };
                a.call_method("setflags", (), Some(&kw))?;
                Ok(a)
            })
            .collect()
    }

    /// Worm (tube) radius h in `units`, or None when the source did not give one.
    #[getter]
    fn worm_radius(&self) -> Option<f64> {
        self.inner.worm_radius()
    }

    /// Name of the length unit ("mm", "um", "sim" for the authors' simulation units,
    /// "unspecified" when the source did not say, ...).
    #[getter]
    fn units(&self) -> String {
        self.inner.units().name().to_string()
    }

    /// Worm identifiers as written by tanglekit (the index unless the file said otherwise).
    #[getter]
    fn ids(&self) -> Vec<usize> {
        self.inner.worms().iter().map(|w| w.id).collect()
    }

    /// The label each worm carried in its source (segmentation label, ...), or None.
    #[getter]
    fn labels(&self) -> Vec<Option<i64>> {
        self.inner.worms().iter().map(|w| w.label).collect()
    }

    /// Where the tangle came from and what was done to it, as a dict.
    #[getter]
    fn provenance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(
            py,
            &serde_json::Value::Object(self.inner.provenance.clone()),
        )
    }

    /// Number of worms.
    #[getter]
    fn n_worms(&self) -> usize {
        self.inner.n_worms()
    }

    /// Number of centreline points over all worms.
    #[getter]
    fn n_points(&self) -> usize {
        self.inner.n_points()
    }

    /// Save in the format the extension names (.json, .csv, .mat, .vtk, .vtp), as
    /// `tanglekit convert` does; the file appears only once complete.
    fn write(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let t = self.inner.clone();
        py.detach(|| tanglekit::io::save_tangle(&t, &path))
            .map_err(to_py)
    }

    fn __len__(&self) -> usize {
        self.inner.n_worms()
    }

    fn __repr__(&self) -> String {
        let h = self
            .inner
            .worm_radius()
            .map(|h| h.to_string())
            .unwrap_or_else(|| "None".into());
        format!(
            "Tangle({} worms, {} points, worm_radius={h}, units='{}')",
            self.inner.n_worms(),
            self.inner.n_points(),
            self.inner.units()
        )
    }
}

/// Read a tangle from any supported file (.json, .csv, .mat, .vtk), as the CLI does.
///
/// `worm_radius` overrides or supplies the radius (the authors' .mat files store none
/// but imply 0.3); `frame` picks a frame of a trajectory .mat (default the last).
#[pyfunction]
#[pyo3(signature = (path, worm_radius = None, frame = None))]
fn read_tangle(
    py: Python<'_>,
    path: PathBuf,
    worm_radius: Option<f64>,
    frame: Option<usize>,
) -> PyResult<PyTangle> {
    let opts = tanglekit::io::LoadOptions { worm_radius, frame };
    let t = py
        .detach(|| tanglekit::io::load_tangle(&path, &opts))
        .map_err(to_py)?;
    Ok(PyTangle { inner: Arc::new(t) })
}

/// A sweep of contact radii given as "START:STOP:COUNT" (as on the command line) or
/// as a (start, stop, count) tuple.
fn radius_range_from(obj: &Bound<'_, PyAny>) -> PyResult<RadiusRange> {
    if let Ok(s) = obj.extract::<String>() {
        return RadiusRange::parse(&s).map_err(|e| invalid(format!("radius_sweep: {e}")));
    }
    let (start, stop, count): (f64, f64, usize) = obj.extract().map_err(|_| {
        invalid("radius_sweep: pass 'START:STOP:COUNT' or a (start, stop, count) tuple")
    })?;
    RadiusRange::parse(&format!("{start:?}:{stop:?}:{count}"))
        .map_err(|e| invalid(format!("radius_sweep: {e}")))
}

/// The result of `analyze`: the quantities of the CLI's analysis.json, as numpy
/// arrays and floats, computed by the same code from the same options.
#[pyclass(module = "tanglekit", name = "Analysis", frozen)]
pub struct PyAnalysis {
    a: Arc<analysis::Analysis>,
    tangle: Arc<Tangle>,
}

fn correlation_dict<'py>(py: Python<'py>, bins: &[CorrelationBin]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let col = |f: fn(&CorrelationBin) -> f64| -> Vec<f64> { bins.iter().map(f).collect() };
    let nan = f64::NAN;
    d.set_item("distance", PyArray1::from_vec(py, col(|b| b.distance)))?;
    d.set_item("lo", PyArray1::from_vec(py, col(|b| b.lo)))?;
    d.set_item("hi", PyArray1::from_vec(py, col(|b| b.hi)))?;
    let opt = |f: fn(&CorrelationBin) -> Option<f64>| -> Vec<f64> {
        bins.iter().map(|b| f(b).unwrap_or(nan)).collect()
    };
    let cnt = |f: fn(&CorrelationBin) -> u64| -> Vec<u64> { bins.iter().map(f).collect() };
    d.set_item(
        "correlation",
        PyArray1::from_vec(py, opt(|b| b.correlation)),
    )?;
    d.set_item("pairs", PyArray1::from_vec(py, cnt(|b| b.pairs)))?;
    d.set_item(
        "intra_correlation",
        PyArray1::from_vec(py, opt(|b| b.intra_correlation)),
    )?;
    d.set_item(
        "intra_pairs",
        PyArray1::from_vec(py, cnt(|b| b.intra_pairs)),
    )?;
    d.set_item(
        "inter_correlation",
        PyArray1::from_vec(py, opt(|b| b.inter_correlation)),
    )?;
    d.set_item(
        "inter_pairs",
        PyArray1::from_vec(py, cnt(|b| b.inter_pairs)),
    )?;
    Ok(d)
}

fn per_worm_field<'py>(py: Python<'py>, f: &[Vec<f64>]) -> Vec<Bound<'py, PyArray1<f64>>> {
    f.iter().map(|v| PyArray1::from_slice(py, v)).collect()
}

#[pymethods]
impl PyAnalysis {
    /// Worm radius h the analysis used.
    #[getter]
    fn worm_radius(&self) -> f64 {
        self.a.worm_radius
    }

    /// Contact tube radius r (default 1.25 h, the paper's h_eff).
    #[getter]
    fn contact_radius(&self) -> f64 {
        self.a.contact_radius
    }

    /// r / h.
    #[getter]
    fn contact_radius_over_h(&self) -> f64 {
        self.a.contact_radius / self.a.worm_radius
    }

    /// Number of worms.
    #[getter]
    fn n_worms(&self) -> usize {
        self.tangle.n_worms()
    }

    /// Number of centreline points.
    #[getter]
    fn n_points(&self) -> usize {
        self.tangle.n_points()
    }

    /// T_c: total contact link per worm at the contact radius (Fig. 2).
    #[getter]
    fn total_contact_link_per_worm(&self) -> f64 {
        self.a.contact.total_contact_link_per_worm
    }

    /// <d>: mean degree of the tangle graph (edges where |cLk| >= 1/2).
    #[getter]
    fn mean_degree(&self) -> f64 {
        self.a.contact.mean_degree
    }

    /// Contact link summed per worm, shape (N,).
    #[getter]
    fn contact_link_per_worm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.a.contact.contact_link_per_worm)
    }

    /// Tangle-graph degree per worm, shape (N,).
    #[getter]
    fn degree<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        PyArray1::from_iter(py, self.a.contact.degree.iter().map(|&d| d as u64))
    }

    /// Number of worm pairs in contact.
    #[getter]
    fn n_contacts(&self) -> usize {
        self.a.contact.contacts.len()
    }

    /// Tangle-graph edges as an (E, 3) float64 array of rows (i, j, cLk), as in
    /// analysis.json (i and j are exact small integers).
    #[getter]
    fn tangle_graph_edges<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let e = &self.a.contact.edges;
        let flat: Vec<f64> = e
            .iter()
            .flat_map(|&(i, j, c)| [i as f64, j as f64, c])
            .collect();
        PyArray1::from_vec(py, flat)
            .reshape([e.len(), 3])
            .expect("E x 3 elements reshape to (E, 3)")
    }

    /// Contact link of every pair in contact, shape (n_contacts,).
    #[getter]
    fn pair_contact_links<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.a.contact.pair_contact_links)
    }

    /// "dense" when the N x N matrices were computed (N <= dense_limit), else "sparse".
    #[getter]
    fn matrix_format(&self) -> &'static str {
        if self.a.dense() {
            "dense"
        } else {
            "sparse"
        }
    }

    /// Linking number of every worm pair, (N, N); None for a sparse analysis (see `pairs`).
    #[getter]
    fn linking_matrix<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        if !self.a.dense() {
            return Ok(None);
        }
        Ok(Some(matrix_to(
            py,
            topology::linking_matrix(&self.a.table).map_err(to_py)?,
        )))
    }

    /// Minimum centreline distance of every worm pair, (N, N); None when sparse.
    #[getter]
    fn min_distance_matrix<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        if !self.a.dense() {
            return Ok(None);
        }
        Ok(Some(matrix_to(
            py,
            topology::min_distance_matrix(&self.a.table).map_err(to_py)?,
        )))
    }

    /// Contact link cLk of every worm pair at the contact radius, (N, N); None when sparse.
    #[getter]
    fn contact_link_matrix<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        if !self.a.dense() {
            return Ok(None);
        }
        Ok(Some(matrix_to(
            py,
            topology::contact_link_matrix(&self.a.table, self.a.contact_radius).map_err(to_py)?,
        )))
    }

    /// The pairs the analysis computed (all of them when dense, else those that can be
    /// in contact), as a dict of arrays `i`, `j`, `linking`, `min_distance`.
    #[getter]
    fn pairs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = &self.a.table.records;
        let d = PyDict::new(py);
        d.set_item("i", PyArray1::from_iter(py, r.iter().map(|p| p.i as u64)))?;
        d.set_item("j", PyArray1::from_iter(py, r.iter().map(|p| p.j as u64)))?;
        d.set_item(
            "linking",
            PyArray1::from_iter(py, r.iter().map(|p| p.linking)),
        )?;
        d.set_item(
            "min_distance",
            PyArray1::from_iter(py, r.iter().map(|p| p.min_distance)),
        )?;
        Ok(d)
    }

    /// T_c(r) and <d>(r) over the sweep: a dict of arrays `contact_radius`,
    /// `total_contact_link_per_worm`, `mean_degree` (ready for pandas.DataFrame).
    #[getter]
    fn radius_sweep<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.a.sweep;
        let d = PyDict::new(py);
        d.set_item(
            "contact_radius",
            PyArray1::from_iter(py, s.iter().map(|p| p.contact_radius)),
        )?;
        d.set_item(
            "total_contact_link_per_worm",
            PyArray1::from_iter(py, s.iter().map(|p| p.total_contact_link_per_worm)),
        )?;
        d.set_item(
            "mean_degree",
            PyArray1::from_iter(py, s.iter().map(|p| p.mean_degree)),
        )?;
        Ok(d)
    }

    /// Bending-strain correlation against distance: a dict of arrays (`distance`,
    /// `correlation`, `intra_correlation`, `inter_correlation`, pair counts ...);
    /// NaN where a bin had too few pairs (analysis.json leaves the key out).
    #[getter]
    fn strain_correlation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        correlation_dict(py, &self.a.correlations.strain)
    }

    /// Chirality correlation against distance, laid out as `strain_correlation`.
    #[getter]
    fn chirality_correlation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        correlation_dict(py, &self.a.correlations.chirality)
    }

    /// Distance at which the strain correlation first drops below the threshold, or None.
    #[getter]
    fn strain_decorrelation_distance(&self) -> Option<f64> {
        self.a.strain_decorrelation_distance
    }

    /// Half the strain decorrelation distance: the effective radius h_eff, or None.
    #[getter]
    fn effective_radius_from_strain(&self) -> Option<f64> {
        self.a.strain_decorrelation_distance.map(|d| d / 2.0)
    }

    /// Distance at which the chirality correlation first drops below the threshold, or None.
    #[getter]
    fn chirality_decorrelation_distance(&self) -> Option<f64> {
        self.a.chirality_decorrelation_distance
    }

    /// Correlation threshold of the decorrelation distances.
    #[getter]
    fn decorrelation_threshold(&self) -> f64 {
        self.a.decorrelation_threshold
    }

    /// Tangle spacing l (mean end-to-nearest-worm distance), or None for one worm.
    #[getter]
    fn tangle_spacing(&self) -> Option<f64> {
        self.a.spacing.as_ref().map(|s| s.spacing)
    }

    /// Tangle spacing measured from the last ends only, or None.
    #[getter]
    fn tangle_spacing_last_end(&self) -> Option<f64> {
        self.a.spacing.as_ref().map(|s| s.spacing_last_end)
    }

    /// Bending strain kappa h per worm (list of arrays, at the field points).
    #[getter]
    fn strain<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyArray1<f64>>> {
        per_worm_field(py, &self.a.fields.strain)
    }

    /// Chirality kappa^2 tau per worm (list of arrays).
    #[getter]
    fn chirality<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyArray1<f64>>> {
        per_worm_field(py, &self.a.fields.chirality)
    }

    /// Curvature per worm (list of arrays).
    #[getter]
    fn curvature<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyArray1<f64>>> {
        per_worm_field(py, &self.a.fields.curvature)
    }

    /// Torsion per worm (list of arrays).
    #[getter]
    fn torsion<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyArray1<f64>>> {
        per_worm_field(py, &self.a.fields.torsion)
    }

    /// Signs that the worm radius does not belong to the points; the numbers are still
    /// computed and the user decides.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.a.warnings.clone()
    }

    /// analysis.json without the matrices, as a dict (field_summary, options, provenance ...).
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let r = analysis::report::AnalysisReport::new(&self.a, &self.tangle);
        json_to_py(py, &report_value(&r)?)
    }

    /// Write every output of `tanglekit analyze --out DIR` (analysis.json, CSVs,
    /// figures) into `out`; returns the paths written.
    fn write(&self, py: Python<'_>, out: PathBuf) -> PyResult<Vec<PathBuf>> {
        let (a, t) = (self.a.clone(), self.tangle.clone());
        py.detach(|| tanglekit::output::analysis::write_outputs(&a, &t, &out))
            .map_err(to_py)
    }

    /// The terminal summary the CLI prints.
    fn summary(&self) -> String {
        analysis::report::summary_text(&self.a, &self.tangle)
    }

    fn __repr__(&self) -> String {
        format!(
            "Analysis({} worms, r = {:.4} ({:.2} h): T_c = {:.3}, <d> = {:.3})",
            self.tangle.n_worms(),
            self.a.contact_radius,
            self.a.contact_radius / self.a.worm_radius,
            self.a.contact.total_contact_link_per_worm,
            self.a.contact.mean_degree
        )
    }
}

/// Analyse a tangle as `tanglekit analyze` does: fields, correlations, contact and
/// the tangle graph at one radius and over a sweep, and the tangle spacing.
///
/// The options are the CLI's, with its defaults (contact radius 1.25 h, sweep
/// 0.5h:2.5h:41, correlation bins h/4 up to 10 h), so equal options give equal numbers.
#[pyfunction]
#[pyo3(signature = (tangle, contact_radius = None, radius_sweep = None, dense_limit = analysis::DEFAULT_DENSE_LIMIT, correlation_bin = None, correlation_max = None, min_arc_separation = 0.0, resample = None, worm_radius = None))]
#[allow(clippy::too_many_arguments)]
fn analyze(
    py: Python<'_>,
    tangle: &PyTangle,
    contact_radius: Option<f64>,
    radius_sweep: Option<&Bound<'_, PyAny>>,
    dense_limit: usize,
    correlation_bin: Option<f64>,
    correlation_max: Option<f64>,
    min_arc_separation: f64,
    resample: Option<f64>,
    worm_radius: Option<f64>,
) -> PyResult<PyAnalysis> {
    let sweep = radius_sweep.map(radius_range_from).transpose()?;
    let mut t = tangle.inner.clone();
    if let Some(h) = worm_radius {
        Arc::make_mut(&mut t)
            .set_worm_radius(Some(h))
            .map_err(|e| to_py(e.into()))?;
    }
    let h = t
        .require_radius(Path::new("tangle"))
        .map_err(|_| invalid("the tangle has no worm radius: pass worm_radius=H to analyze (or to read_tangle / Tangle.from_curves)"))?;
    let mut corr = CorrelationOptions::for_worm_radius(h);
    if let Some(b) = correlation_bin {
        corr.bin_width = b;
    }
    if let Some(m) = correlation_max {
        corr.max_distance = m;
    }
    corr.min_arc_separation = min_arc_separation;
    let opts = AnalyzeOptions {
        contact_radius,
        sweep,
        dense_limit,
        correlation: Some(corr),
        resample_spacing: resample,
        ..AnalyzeOptions::default()
    };
    let tc = t.clone();
    let a = py.detach(|| analysis::analyze(&tc, &opts)).map_err(to_py)?;
    Ok(PyAnalysis {
        a: Arc::new(a),
        tangle: t,
    })
}

/// Gauss linking number of two polylines given as (n, 3) arrays.
///
/// Open curves give the real-valued Gauss integral the paper's contact link is built
/// on; closing a curve (repeating its first point at the end) gives an integer.
#[pyfunction]
fn linking_number(py: Python<'_>, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<f64> {
    let a = points_from(py, a, "a")?;
    let b = points_from(py, b, "b")?;
    Ok(py.detach(|| topology::linking_number(&a, &b)))
}

/// Linking numbers of every pair of curves, an (N, N) symmetric array with zero diagonal.
#[pyfunction]
fn linking_matrix<'py>(
    py: Python<'py>,
    curves: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    use rayon::prelude::*;
    let c = curves_from(py, curves)?;
    let n = c.len();
    let m = py.detach(|| {
        let pairs: Vec<(usize, usize)> = (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .collect();
        let lk: Vec<f64> = pairs
            .par_iter()
            .map(|&(i, j)| topology::linking_number(&c[i], &c[j]))
            .collect();
        let mut m = numpy::ndarray::Array2::<f64>::zeros((n, n));
        for (&(i, j), &v) in pairs.iter().zip(&lk) {
            m[[i, j]] = v;
            m[[j, i]] = v;
        }
        m
    });
    Ok(matrix_to(py, m))
}

fn model_settings(
    gamma: f64,
    loop_number: f64,
    noise: f64,
    contact: f64,
    length: f64,
    step: Option<f64>,
) -> Settings {
    Settings {
        gamma,
        loop_number,
        noise,
        contact,
        length,
        step: step.unwrap_or(meanfield::DEFAULT_STEP),
    }
}

fn lattice_from(s: &str) -> PyResult<Obstacles> {
    let l: Lattice = s
        .parse()
        .map_err(|e: String| invalid(format!("lattice: {e}")))?;
    Ok(Obstacles::Lattice(l))
}

/// Mean-field tangling index T at one gait (gamma, R), as `tanglekit tangling-index`.
///
/// Returns (T, standard error). The defaults are the paper's Fig. 4C settings; the
/// trajectories are drawn as the CLI draws them, so equal seeds give equal numbers.
#[pyfunction]
#[pyo3(signature = (gamma, loop_number, samples = 2000, noise = 0.4, contact = 1.0 / 3.0, length = 25.0, lattice = "square", step = None, seed = 1))]
#[allow(clippy::too_many_arguments)]
fn tangling_index(
    py: Python<'_>,
    gamma: f64,
    loop_number: f64,
    samples: usize,
    noise: f64,
    contact: f64,
    length: f64,
    lattice: &str,
    step: Option<f64>,
    seed: u64,
) -> PyResult<(f64, f64)> {
    let s = model_settings(gamma, loop_number, noise, contact, length, step);
    s.validate().map_err(to_py)?;
    if samples < 2 {
        return Err(invalid(
            "samples must be at least 2 to give a standard error",
        ));
    }
    let obs = lattice_from(lattice)?;
    let e = py.detach(|| meanfield::tangling_index_parallel(&s, &obs, samples, seed));
    if !(e.mean.is_finite() && e.stderr.is_finite()) {
        return Err(invalid(format!(
            "numerical failure: T = {} +- {}",
            e.mean, e.stderr
        )));
    }
    Ok((e.mean, e.stderr))
}

/// T over a grid of gaits, as `tanglekit phase-diagram`: returns (T, stderr), each
/// of shape (len(loop_numbers), len(gammas)).
///
/// Cell (j, i) draws from the random stream j * len(gammas) + i, as the CLI's cells
/// do, so a grid equal to the CLI's gives its phase.csv exactly, whatever the thread
/// count.
#[pyfunction]
#[pyo3(signature = (gammas, loop_numbers, samples = 400, noise = 0.4, contact = 1.0 / 3.0, length = 25.0, lattice = "square", step = None, seed = 1))]
#[allow(clippy::too_many_arguments)]
#[allow(clippy::type_complexity)]
fn phase_diagram<'py>(
    py: Python<'py>,
    gammas: Vec<f64>,
    loop_numbers: Vec<f64>,
    samples: usize,
    noise: f64,
    contact: f64,
    length: f64,
    lattice: &str,
    step: Option<f64>,
    seed: u64,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
    use rayon::prelude::*;
    if gammas.is_empty() || loop_numbers.is_empty() {
        return Err(invalid(
            "gammas and loop_numbers must each hold at least one value",
        ));
    }
    if samples < 2 {
        return Err(invalid(
            "samples must be at least 2 to give a standard error",
        ));
    }
    for &r in &loop_numbers {
        for &g in &gammas {
            model_settings(g, r, noise, contact, length, step)
                .validate()
                .map_err(to_py)?;
        }
    }
    let obs = lattice_from(lattice)?;
    let ng = gammas.len();
    let n = ng * loop_numbers.len();
    let cells: Vec<(f64, f64)> = py.detach(|| {
        (0..n)
            .into_par_iter()
            .map_init(meanfield::tangling::Workspace::default, |ws, k| {
                let s = model_settings(
                    gammas[k % ng],
                    loop_numbers[k / ng],
                    noise,
                    contact,
                    length,
                    step,
                );
                let mut rng = tanglekit::util::rng_for(seed, k as u64);
                let e = meanfield::tangling_index(&s, &obs, samples, &mut rng, ws);
                (e.mean, e.stderr)
            })
            .collect()
    });
    let shape = [loop_numbers.len(), ng];
    let t = PyArray1::from_iter(py, cells.iter().map(|c| c.0)).reshape(shape)?;
    let se = PyArray1::from_iter(py, cells.iter().map(|c| c.1)).reshape(shape)?;
    Ok((t, se))
}

/// The CLI's checks of the reconstruction settings, so both reject the same values
/// with the same words.
#[allow(clippy::too_many_arguments)]
fn reconstruct_options(
    worm_radius: Option<f64>,
    k: usize,
    kernel_width: f64,
    landmark_spacing: f64,
    core_fraction: f64,
    bin_width: f64,
    spacing: f64,
    iterations: usize,
    min_voxels: usize,
) -> PyResult<ReconstructOptions> {
    for (name, v) in [
        ("kernel_width", kernel_width),
        ("landmark_spacing", landmark_spacing),
        ("bin_width", bin_width),
        ("spacing", spacing),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(format!("{name} {v} must be a positive number")));
        }
    }
    if !(0.0..1.0).contains(&core_fraction) {
        return Err(invalid(format!(
            "core_fraction {core_fraction} must lie in [0, 1)"
        )));
    }
    if k < 2 {
        return Err(invalid(format!("k {k} must be at least 2")));
    }
    Ok(ReconstructOptions {
        centreline: CentrelineOptions {
            worm_radius,
            k,
            kernel_width,
            landmark_spacing,
            core_fraction,
            bin_width,
            spacing,
            iterations,
            min_voxels,
            ..Default::default()
        },
        progress: false,
        ..Default::default()
    })
}

fn reconstruct_result<'py>(
    py: Python<'py>,
    vol: &LabelVolume,
    opts: &ReconstructOptions,
) -> PyResult<(PyTangle, Bound<'py, PyAny>)> {
    let (t, diag) = py
        .detach(|| reconstruct::reconstruct_labels(vol, opts))
        .map_err(to_py)?;
    let report = report_value(&diag)?;
    Ok((PyTangle { inner: Arc::new(t) }, json_to_py(py, &report)?))
}

/// The name a numpy volume goes by in messages and reports: it has no file.
const NUMPY_VOLUME: &str = "<numpy volume>";

/// A label volume from a numpy array indexed [i, j, k] (as nibabel's `get_fdata()`
/// gives it) and its 4 x 4 voxel-to-world affine (nibabel's `.affine`).
///
/// Voxels are taken in NIfTI file order (i fastest) and a lone nonzero value is split
/// into connected components, as the file reader does, so that a volume read by
/// nibabel reconstructs exactly as the same file given to the CLI.
fn label_volume_from(
    volume: &Bound<'_, PyAny>,
    affine: &Bound<'_, PyAny>,
    units: &str,
) -> PyResult<LabelVolume> {
    let py = volume.py();
    let np = py.import("numpy")?;
    let v = np
        .call_method1("asarray", (volume, "float64"))
        .map_err(|e| invalid(format!("volume: cannot be read as numbers ({e})")))?
        .cast_into::<PyArray3<f64>>()
        .map_err(|_| invalid("volume: expected a 3-D array indexed [i, j, k]"))?;
    let a = np
        .call_method1("asarray", (affine, "float64"))?
        .cast_into::<PyArray2<f64>>()
        .map_err(|_| invalid("affine: expected a 4 x 4 array"))?;
    let a = a.readonly();
    let a = a.as_array();
    if a.shape() != [4, 4] || a.iter().any(|x| !x.is_finite()) {
        return Err(invalid(
            "affine: expected a finite 4 x 4 voxel-to-world matrix (nibabel's img.affine)",
        ));
    }
    let m = Matrix4::from_fn(|r, c| a[[r, c]]);
    if m.fixed_view::<3, 3>(0, 0).determinant().abs() < 1e-300 {
        return Err(invalid(
            "affine: its 3 x 3 part is singular, so voxels have no extent; pass the volume's real affine",
        ));
    }
    let ro = v.readonly();
    let arr = ro.as_array();
    let sh = arr.shape();
    let dims = [sh[0], sh[1], sh[2]];
    if dims.iter().any(|&d| d == 0 || d > u32::MAX as usize) {
        return Err(invalid(format!(
            "volume: shape {dims:?} is empty or too large"
        )));
    }
    let mut labels: BTreeMap<i64, Vec<[u32; 3]>> = BTreeMap::new();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let x = arr[[i, j, k]];
                if x == 0.0 {
                    continue;
                }
                if !(x.is_finite() && x.fract() == 0.0 && x.abs() < 9.0e15) {
                    return Err(invalid(format!(
                        "volume[{i}, {j}, {k}] = {x} is not an integer label: reconstruct wants a segmentation (one integer label per worm, 0 = background), not intensities"
                    )));
                }
                labels
                    .entry(x as i64)
                    .or_default()
                    .push([i as u32, j as u32, k as u32]);
            }
        }
    }
    if labels.is_empty() {
        return Err(invalid(format!(
            "volume: all {} voxels are background (0); check that this is the segmentation",
            dims[0] * dims[1] * dims[2]
        )));
    }
    let mut warnings = Vec::new();
    let binary_mask = labels.len() == 1;
    if binary_mask {
        let (&lab, _) = labels.iter().next().expect("one label");
        let voxels = labels.remove(&lab).expect("one label");
        let comps = reconstruct::nifti::connected_components(&voxels);
        if comps.len() > 1 {
            warnings.push(format!(
                "binary mask (only label {lab}): split into {} 26-connected components labelled 1..{}; worms that touch merge into one component",
                comps.len(),
                comps.len()
            ));
            for (c, comp) in comps.into_iter().enumerate() {
                labels.insert(c as i64 + 1, comp);
            }
        } else {
            labels.insert(lab, voxels);
        }
    }
    Ok(LabelVolume {
        path: PathBuf::from(NUMPY_VOLUME),
        dims,
        affine: m,
        units: units.to_string(),
        labels,
        transform_source: "affine (numpy)".into(),
        warnings,
        binary_mask,
    })
}

/// Reconstruct one centreline per label of a segmented volume held in numpy, as
/// `tanglekit reconstruct` does for a file; returns (tangle, report), the report being
/// what reconstruct.json holds.
///
/// `volume` is indexed [i, j, k] with integer labels (0 = background); `affine` maps
/// voxel indices (i, j, k, 1) to world coordinates in `units`. Settings other than
/// `worm_radius` (default: estimated per label) are in units of h, with the CLI's defaults.
#[pyfunction]
#[pyo3(signature = (volume, affine, worm_radius = None, units = "mm", k = 12, kernel_width = 0.6, landmark_spacing = 0.35, core_fraction = 0.65, bin_width = 0.6, spacing = 0.5, iterations = 4, min_voxels = 30))]
#[pyo3(name = "reconstruct")]
#[allow(clippy::too_many_arguments)]
fn reconstruct_volume<'py>(
    py: Python<'py>,
    volume: &Bound<'py, PyAny>,
    affine: &Bound<'py, PyAny>,
    worm_radius: Option<f64>,
    units: &str,
    k: usize,
    kernel_width: f64,
    landmark_spacing: f64,
    core_fraction: f64,
    bin_width: f64,
    spacing: f64,
    iterations: usize,
    min_voxels: usize,
) -> PyResult<(PyTangle, Bound<'py, PyAny>)> {
    let opts = reconstruct_options(
        worm_radius,
        k,
        kernel_width,
        landmark_spacing,
        core_fraction,
        bin_width,
        spacing,
        iterations,
        min_voxels,
    )?;
    let vol = label_volume_from(volume, affine, units)?;
    reconstruct_result(py, &vol, &opts)
}

/// Reconstruct from a NIfTI label volume file (.nii, .nii.gz, .hdr/.img), exactly as
/// `tanglekit reconstruct FILE` does; returns (tangle, report).
#[pyfunction]
#[pyo3(signature = (path, worm_radius = None, k = 12, kernel_width = 0.6, landmark_spacing = 0.35, core_fraction = 0.65, bin_width = 0.6, spacing = 0.5, iterations = 4, min_voxels = 30))]
#[allow(clippy::too_many_arguments)]
fn reconstruct_file<'py>(
    py: Python<'py>,
    path: PathBuf,
    worm_radius: Option<f64>,
    k: usize,
    kernel_width: f64,
    landmark_spacing: f64,
    core_fraction: f64,
    bin_width: f64,
    spacing: f64,
    iterations: usize,
    min_voxels: usize,
) -> PyResult<(PyTangle, Bound<'py, PyAny>)> {
    let opts = reconstruct_options(
        worm_radius,
        k,
        kernel_width,
        landmark_spacing,
        core_fraction,
        bin_width,
        spacing,
        iterations,
        min_voxels,
    )?;
    let vol = py
        .detach(|| reconstruct::read_labels(&path))
        .map_err(to_py)?;
    reconstruct_result(py, &vol, &opts)
}

/// Read a NIfTI label volume as (labels, affine): an int64 array indexed [i, j, k]
/// and the 4 x 4 voxel-to-world matrix, for machines without nibabel. A binary mask
/// comes back already split into components, as `reconstruct` sees it.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn read_volume<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<(Bound<'py, PyArray3<i64>>, Bound<'py, PyArray2<f64>>)> {
    let vol = py
        .detach(|| reconstruct::read_labels(&path))
        .map_err(to_py)?;
    let [ni, nj, nk] = vol.dims;
    let mut data = numpy::ndarray::Array3::<i64>::zeros((ni, nj, nk));
    for (&lab, vox) in &vol.labels {
        for v in vox {
            data[[v[0] as usize, v[1] as usize, v[2] as usize]] = lab;
        }
    }
    let a = numpy::ndarray::Array2::from_shape_fn((4, 4), |(r, c)| vol.affine[(r, c)]);
    Ok((
        PyArray3::from_owned_array(py, data),
        PyArray2::from_owned_array(py, a),
    ))
}

/// Tubes of radius h around a tangle's centrelines as a label volume (label = worm
/// index + 1), as `tanglekit voxelize`: returns (labels, affine), labels an int64 array
/// indexed [i, j, k]. The control experiment: voxelize, reconstruct, compare.
///
/// `voxel_size` is one number or (sx, sy, sz) in the tangle's units; `noise` roughens
/// the tube boundary (radius h (1 + noise g), g drawn per voxel from `seed`).
#[pyfunction]
#[pyo3(signature = (tangle, voxel_size, worm_radius = None, noise = 0.0, seed = 0, margin = 2))]
#[allow(clippy::type_complexity)]
fn voxelize<'py>(
    py: Python<'py>,
    tangle: &PyTangle,
    voxel_size: &Bound<'py, PyAny>,
    worm_radius: Option<f64>,
    noise: f64,
    seed: u64,
    margin: usize,
) -> PyResult<(Bound<'py, PyArray3<i64>>, Bound<'py, PyArray2<f64>>)> {
    let size: [f64; 3] = match voxel_size.extract::<f64>() {
        Ok(s) => [s; 3],
        Err(_) => voxel_size
            .extract()
            .map_err(|_| invalid("voxel_size: pass one number or three (sx, sy, sz)"))?,
    };
    let opts = reconstruct::VoxelizeOptions {
        voxel_size: size,
        radius: worm_radius.or(tangle.inner.worm_radius()),
        noise,
        seed,
        margin,
        ..Default::default()
    };
    let t = tangle.inner.clone();
    let v = py
        .detach(|| reconstruct::voxelize(&t, &opts))
        .map_err(to_py)?;
    let [ni, nj, nk] = v.dims;
    use numpy::ndarray::ShapeBuilder;
    // The library's buffer is i fastest (NIfTI order), which is numpy's Fortran order.
    let data = numpy::ndarray::Array3::from_shape_vec(
        (ni, nj, nk).f(),
        v.labels.iter().map(|&l| l as i64).collect(),
    )
    .map_err(|e| invalid(e.to_string()))?;
    let a = numpy::ndarray::Array2::from_shape_fn((4, 4), |(r, c)| v.affine[(r, c)]);
    Ok((
        PyArray3::from_owned_array(py, data),
        PyArray2::from_owned_array(py, a),
    ))
}

/// The CLI's fit-gait options, checked with the CLI's words.
fn gait_options(
    method: &str,
    cutoff: Option<&Bound<'_, PyAny>>,
    ell: Option<f64>,
    min_frames: usize,
) -> PyResult<FitOptions> {
    let methods = Methods::parse(method)
        .ok_or_else(|| invalid(format!("method '{method}': use paper, likelihood or both")))?;
    let cutoff = match cutoff {
        None => None,
        Some(c) => {
            let v = match c.extract::<f64>() {
                Ok(v) => Some(v).filter(|v| v.is_finite() && *v > 0.0),
                Err(_) => c
                    .extract::<String>()
                    .ok()
                    .and_then(|s| gait::parse_duration(&s)),
            };
            Some(v.ok_or_else(|| {
                invalid("cutoff: give a positive period in seconds or such as '15ms' or '1.5s'")
            })?)
        }
    };
    let opts = FitOptions {
        methods,
        cutoff,
        ell,
        min_frames: min_frames.max(4),
        ..Default::default()
    };
    opts.validate().map_err(to_py)?;
    Ok(opts)
}

fn read_options(pixel_size: Option<f64>, frame_interval: Option<f64>) -> PyResult<ReadOptions> {
    for (name, v) in [
        ("pixel_size", pixel_size),
        ("frame_interval", frame_interval),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(format!("{name} {v}: must be positive")));
            }
        }
    }
    Ok(ReadOptions {
        pixel_size,
        frame_interval,
    })
}

/// Fit `set` and build its report; `groups` = (what the tracks are grouped by, each
/// track's group) adds the pooled fits, as `fit-gait --group-by` does.
fn fit_report<'py>(
    py: Python<'py>,
    set: TrackSet,
    opts: FitOptions,
    groups: Option<(String, Vec<Option<String>>)>,
) -> PyResult<Bound<'py, PyAny>> {
    let (report, fitted, n) = py.detach(|| {
        let fits = gait::fit_trackset(&set, &opts);
        let fitted = fits
            .iter()
            .filter(|f| f.paper.is_some() || f.likelihood.is_some())
            .count();
        let mut report = gait::report::GaitReport::new(&set, &fits, &opts);
        if let Some((by, labels)) = groups {
            let order = gait::groups_from_labels(&labels, &[]);
            let pooled = gait::fit_groups(&by, &order, &fits, set.dt, &opts);
            report.groups = pooled.iter().map(gait::report::GroupReport::new).collect();
            for (t, l) in report.tracks.iter_mut().zip(labels) {
                t.group = l;
            }
        }
        (report, fitted, set.tracks.len())
    });
    if fitted == 0 {
        return Err(invalid(format!(
            "{}: no track could be fitted ({n} read): give tracks of at least {} consecutive frames",
            report.source, opts.min_frames
        )));
    }
    // As gait.json holds it, schema and version included.
    json_to_py(py, &report_value(&report)?)
}

/// A report as its file holds it (`schema` and `version` stamped on).
fn report_value<R: tanglekit::io::report::Report>(r: &R) -> PyResult<serde_json::Value> {
    tanglekit::io::report::to_value(r).map_err(to_py)
}

// --- simulation -------------------------------------------------------------------

/// What a Python `simulate` keeps of every saved frame, and the callback that may stop
/// the run: an observer of the library's runner like the file writers.
struct FrameCollector {
    callback: Option<Py<PyAny>>,
    steps: Vec<u64>,
    times: Vec<f64>,
    total_contact_link: Vec<f64>,
    mean_degree: Vec<f64>,
    frames: Vec<Vec<Vec<P3>>>,
    /// The callback's exception, re-raised once the run has unwound.
    error: Option<PyErr>,
}

impl tanglekit::sim::observe::Observer for FrameCollector {
    fn frame(
        &mut self,
        f: &tanglekit::sim::observe::FrameView,
    ) -> tanglekit::Result<tanglekit::sim::observe::Flow> {
        use tanglekit::sim::observe::Flow;
        // A frame on the checkpoint's step may be seen twice after a resume; keep it once.
        if self.steps.last() == Some(&f.contact.step) {
            return Ok(Flow::Continue);
        }
        let curves: Vec<Vec<P3>> = f.tangle.worms().iter().map(|w| w.points.clone()).collect();
        self.steps.push(f.contact.step);
        self.times.push(f.contact.time);
        self.total_contact_link
            .push(f.contact.total_contact_link_per_worm);
        self.mean_degree.push(f.contact.mean_degree);
        let Some(cb) = &self.callback else {
            self.frames.push(curves);
            return Ok(Flow::Continue);
        };
        let answer = Python::attach(|py| -> PyResult<bool> {
            let d = PyDict::new(py);
            d.set_item("index", f.index)?;
            d.set_item("step", f.contact.step)?;
            d.set_item("time", f.contact.time)?;
            d.set_item(
                "total_contact_link_per_worm",
                f.contact.total_contact_link_per_worm,
            )?;
            d.set_item("mean_degree", f.contact.mean_degree)?;
            let arrays: Vec<_> = curves.iter().map(|c| points_to(py, c)).collect();
            d.set_item("curves", arrays)?;
            cb.call1(py, (d,))?.bind(py).is_truthy()
        });
        self.frames.push(curves);
        match answer {
            Ok(true) => Ok(Flow::Stop),
            Ok(false) => Ok(Flow::Continue),
            Err(e) => {
                let msg = format!("the simulate callback raised at frame {}: {e}", f.index);
                self.error = Some(e);
                Err(tanglekit::Error::Invalid(msg))
            }
        }
    }
}

/// A finished (or stopped) simulation: the saved frames and T_c(t).
#[pyclass(module = "tanglekit", name = "Simulation", frozen)]
pub struct PySimulation {
    steps: Vec<u64>,
    times: Vec<f64>,
    total_contact_link: Vec<f64>,
    mean_degree: Vec<f64>,
    frames: Vec<Vec<Vec<P3>>>,
    summary: serde_json::Value,
    units: String,
    worm_radius: f64,
}

#[pymethods]
impl PySimulation {
    /// Positions of every saved frame: an (F, N, n, 3) array when all N worms have n
    /// points (the simulator's scenes do), else a list (frames) of lists (worms) of
    /// (n_i, 3) arrays. Frame 0 is the start; coordinates in `units`.
    #[getter]
    fn frames<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let n = self
            .frames
            .first()
            .and_then(|f| f.first())
            .map_or(0, |w| w.len());
        let equal = self.frames.iter().all(|f| f.iter().all(|w| w.len() == n));
        if equal && !self.frames.is_empty() {
            let nw = self.frames[0].len();
            let flat: Vec<f64> = self
                .frames
                .iter()
                .flatten()
                .flatten()
                .flat_map(|p| [p.x, p.y, p.z])
                .collect();
            let a = PyArray1::from_vec(py, flat).reshape([self.frames.len(), nw, n, 3])?;
            return Ok(a.into_any());
        }
        let list: Vec<Vec<Bound<'py, PyArray2<f64>>>> = self
            .frames
            .iter()
            .map(|f| f.iter().map(|w| points_to(py, w)).collect())
            .collect();
        Ok(list.into_pyobject(py)?.into_any())
    }

    /// Simulated time of every saved frame (time units of the preset).
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.times.clone())
    }

    /// Step number of every saved frame.
    #[getter]
    fn steps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        PyArray1::from_vec(py, self.steps.clone())
    }

    /// T_c(t): total contact link per worm at each saved frame, at the contact radius
    /// h_eff of the run (`summary["contact_radius"]`), as contact_link.csv holds it.
    #[getter]
    fn total_contact_link_per_worm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.total_contact_link.clone())
    }

    /// Mean degree of the tangle graph at each saved frame.
    #[getter]
    fn mean_degree<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.mean_degree.clone())
    }

    /// summary.json as a dict (steps, status `finished`/`stopped`/`diverged`,
    /// parameters, seeding, final T_c, timings).
    #[getter]
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &self.summary)
    }

    /// The last saved frame as a Tangle (worm radius h of the run, in `units`).
    #[getter]
    fn final_tangle(&self) -> PyResult<PyTangle> {
        let f = self
            .frames
            .last()
            .ok_or_else(|| invalid("the simulation saved no frame"))?;
        let worms = f
            .iter()
            .enumerate()
            .map(|(i, w)| Worm::new(i, w.clone()))
            .collect();
        let t = Tangle::new(worms, Some(self.worm_radius), self.units.as_str())
            .map_err(|e| to_py(e.into()))?;
        Ok(PyTangle { inner: Arc::new(t) })
    }

    /// Length unit of the frames (`sim` for simulation units, `mm` for the paper preset).
    #[getter]
    fn units(&self) -> String {
        self.units.clone()
    }

    fn __len__(&self) -> usize {
        self.frames.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Simulation({} frames, T_c {:.3} -> {:.3})",
            self.frames.len(),
            self.total_contact_link.first().copied().unwrap_or(f64::NAN),
            self.total_contact_link.last().copied().unwrap_or(f64::NAN)
        )
    }
}

/// A scratch directory for a run's checkpoint and summary when the caller keeps no
/// files, removed when dropped.
struct ScratchDir(PathBuf);

impl ScratchDir {
    fn new() -> PyResult<Self> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static N: AtomicU64 = AtomicU64::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let d = std::env::temp_dir().join(format!(
            "tanglekit-simulate-{}-{nanos}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&d)
            .map_err(|e| PyOSError::new_err(format!("{}: {e}", d.display())))?;
        Ok(ScratchDir(d))
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Simulate active elastic worms started from `tangle`, as `tanglekit simulate
/// --from-tangle` does, and return the saved frames, their times and T_c(t).
///
/// `preset` is `tangling`, `untangling` or `paper`; `params` a dict overriding any
/// parameter by its params-file key (`{"chirality": 2.0, "q": 0.5}`); `steps`,
/// `frames`, `seed` and `dt` override the preset's. With `out`, every file the CLI
/// writes (contact_link.csv, frames/, final.json, summary.json, figures unless
/// `images=False`) is written there too, identical to the CLI's; without it nothing is
/// kept on disk. `callback(frame)` is called at every saved frame with a dict
/// (`index`, `step`, `time`, `total_contact_link_per_worm`, `mean_degree`, `curves`);
/// a true return value stops the run after that frame (the summary's status is then
/// `stopped`), and an exception it raises ends the run and is re-raised. The GIL is
/// released while the simulator steps.
#[pyfunction]
#[pyo3(signature = (tangle, preset = "tangling", steps = None, frames = None, seed = None, dt = None, params = None, out = None, images = true, rescale = true, callback = None))]
#[allow(clippy::too_many_arguments)]
fn simulate(
    py: Python<'_>,
    tangle: &PyTangle,
    preset: &str,
    steps: Option<u64>,
    frames: Option<u64>,
    seed: Option<u64>,
    dt: Option<f64>,
    params: Option<&Bound<'_, PyAny>>,
    out: Option<PathBuf>,
    images: bool,
    rescale: bool,
    callback: Option<Py<PyAny>>,
) -> PyResult<PySimulation> {
    use tanglekit::sim::{params::Params, scene};
    let mut p = Params::preset(preset).map_err(to_py)?;
    if let Some(d) = params {
        let text: String = py
            .import("json")?
            .call_method1("dumps", (d,))
            .map_err(|e| invalid(format!("params: not a JSON-like dict ({e})")))?
            .extract()?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| invalid(format!("params: {e}")))?;
        p = p
            .apply_value(&v)
            .map_err(|e| invalid(format!("params: {e}")))?;
    }
    let overrides = scene::Overrides {
        steps,
        frames,
        seed,
        dt,
    };
    let seed_opts = scene::SeedOptions {
        rescale,
        ..Default::default()
    };
    let t = tangle.inner.clone();
    let scratch = match out {
        Some(_) => None,
        None => Some(ScratchDir::new()?),
    };
    let dir = out
        .clone()
        .unwrap_or_else(|| scratch.as_ref().expect("scratch without out").0.clone());
    let opts = tanglekit::output::sim::RunOptions {
        out: dir,
        checkpoint_every: None,
        images: out.is_some() && images,
        frame_files: out.is_some(),
        progress: false,
    };
    let mut collect = FrameCollector {
        callback,
        steps: Vec::new(),
        times: Vec::new(),
        total_contact_link: Vec::new(),
        mean_degree: Vec::new(),
        frames: Vec::new(),
        error: None,
    };
    let result = py.detach(|| -> tanglekit::Result<_> {
        let scene::Prepared {
            system: sys,
            params: p,
            report: rep,
            units,
        } = scene::prepare(&t, &p, &overrides, &seed_opts)?;
        let mut obs: [&mut dyn tanglekit::sim::observe::Observer; 1] = [&mut collect];
        let summary = if out.is_some() {
            tanglekit::output::sim::run_to_dir(sys, &p, Some(&rep), &units, &opts, &mut obs)?
        } else {
            // Nothing kept: only the runner's own checkpoint-free summary, in scratch.
            let cfg = tanglekit::sim::run::RunConfig {
                out: opts.out.clone(),
                checkpoint_every: None,
            };
            tanglekit::sim::run::start(sys, &p, Some(&rep), &units, &cfg, &mut obs)?
        };
        Ok((summary, units, p.h))
    });
    if let Some(e) = collect.error.take() {
        return Err(e);
    }
    let (summary, units, h) = result.map_err(to_py)?;
    Ok(PySimulation {
        steps: collect.steps,
        times: collect.times,
        total_contact_link: collect.total_contact_link,
        mean_degree: collect.mean_degree,
        frames: collect.frames,
        summary: report_value(&summary)?,
        units,
        worm_radius: h,
    })
}

/// The name a table of tracks goes by in messages: it has no file.
const TRACK_TABLE: &str = "<tracks table>";

/// A table of tracks as CSV text, so that it goes through the very parser (column
/// recognition, unit handling, gap and duplicate checks) that reads the CLI's files.
fn tracks_csv(py: Python<'_>, tracks: &Bound<'_, PyAny>) -> PyResult<Vec<u8>> {
    let np = py.import("numpy")?;
    // A pandas DataFrame, a dict of arrays or a mapping: anything with keys() and [].
    let keys: Vec<String> = tracks
        .call_method0("keys")
        .map_err(|_| invalid("tracks: pass a pandas DataFrame or a dict of arrays"))?
        .try_iter()?
        .map(|k| k.and_then(|k| k.str().map(|s| s.to_string())))
        .collect::<PyResult<_>>()?;
    let mut cols: Vec<Vec<f64>> = Vec::new();
    let mut kept: Vec<String> = Vec::new();
    for k in &keys {
        let a = match np.call_method1("asarray", (tracks.get_item(k.as_str())?, "float64")) {
            Ok(a) => a,
            // A TrackMate table read with pandas carries text columns (LABEL, ...) that
            // the fit does not use; only the position, time and track columns must be
            // numbers.
            Err(_) if !gait::tracks::is_read_column(k) => continue,
            Err(e) => {
                return Err(invalid(format!(
                    "tracks['{k}']: not numbers ({e}); a TrackMate CSV read with pandas \
                     needs its three name and unit rows skipped: \
                     pandas.read_csv(path, skiprows=[1, 2, 3])"
                )))
            }
        };
        let a = a
            .cast_into::<PyArray1<f64>>()
            .map_err(|_| invalid(format!("tracks['{k}']: expected a 1-D column")))?;
        cols.push(a.readonly().as_slice()?.to_vec());
        kept.push(k.clone());
    }
    let keys = kept;
    let n = cols.first().map_or(0, |c| c.len());
    if let Some((k, c)) = keys.iter().zip(&cols).find(|(_, c)| c.len() != n) {
        return Err(invalid(format!(
            "tracks['{k}']: {} rows, but '{}' has {n}; columns must be equally long",
            c.len(),
            keys[0]
        )));
    }
    let mut out = keys.join(",").into_bytes();
    out.push(b'\n');
    for r in 0..n {
        let row: Vec<String> = cols
            .iter()
            .map(|c| {
                let x = c[r];
                if x.is_nan() {
                    String::new()
                } else {
                    format!("{x:?}")
                }
            })
            .collect();
        out.extend_from_slice(row.join(",").as_bytes());
        out.push(b'\n');
    }
    Ok(out)
}

/// Fit the gait (alpha, lambda, v, gamma and, with `ell`, R) of worm-head tracks
/// given as a pandas DataFrame or a dict of arrays, as `tanglekit fit-gait` does.
///
/// Columns are TrackMate's (`TRACK_ID`, `POSITION_X`, `POSITION_Y`, `POSITION_T`) or
/// `track`, `t`, `x`, `y`; positions in mm (or pixels with `pixel_size`), times in s
/// (or frames with `frame_interval`). Returns the gait.json report as a dict;
/// `pandas.json_normalize(report["tracks"])` makes it a table.
#[pyfunction]
#[pyo3(signature = (tracks, method = "both", cutoff = None, ell = None, pixel_size = None, frame_interval = None, min_frames = 20))]
#[allow(clippy::too_many_arguments)]
fn fit_gait<'py>(
    py: Python<'py>,
    tracks: &Bound<'py, PyAny>,
    method: &str,
    cutoff: Option<&Bound<'py, PyAny>>,
    ell: Option<f64>,
    pixel_size: Option<f64>,
    frame_interval: Option<f64>,
    min_frames: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let opts = gait_options(method, cutoff, ell, min_frames)?;
    let ro = read_options(pixel_size, frame_interval)?;
    let csv = tracks_csv(py, tracks)?;
    let set = tanglekit::gait::tracks::parse_tracks_csv(&csv, Path::new(TRACK_TABLE), &ro)
        .map_err(to_py)?;
    fit_report(py, set, opts, None)
}

/// Fit the gait of the tracks in a file (TrackMate spots CSV, session or track XML,
/// or `track,t,x,y` CSV), as `tanglekit fit-gait FILE`; returns the gait.json report.
/// `group_by` names a CSV column whose values group the tracks into pooled fits
/// (`report["groups"]`), as `fit-gait --group-by COLUMN`; `"file"` pools all tracks.
#[pyfunction]
#[pyo3(signature = (path, method = "both", cutoff = None, ell = None, pixel_size = None, frame_interval = None, min_frames = 20, group_by = None))]
#[allow(clippy::too_many_arguments)]
fn fit_gait_file<'py>(
    py: Python<'py>,
    path: PathBuf,
    method: &str,
    cutoff: Option<&Bound<'py, PyAny>>,
    ell: Option<f64>,
    pixel_size: Option<f64>,
    frame_interval: Option<f64>,
    min_frames: usize,
    group_by: Option<String>,
) -> PyResult<Bound<'py, PyAny>> {
    let opts = gait_options(method, cutoff, ell, min_frames)?;
    if group_by.is_some() && !opts.methods.likelihood {
        return Err(invalid(
            "group_by pools tracks in the likelihood fit: use method 'likelihood' or 'both'",
        ));
    }
    let ro = read_options(pixel_size, frame_interval)?;
    let set = py
        .detach(|| tanglekit::gait::tracks::read_tracks(&path, &ro))
        .map_err(to_py)?;
    let groups = match group_by {
        None => None,
        Some(by) if by == "file" => {
            let name = path.display().to_string();
            Some((by, vec![Some(name); set.tracks.len()]))
        }
        Some(by) => {
            let col = tanglekit::gait::tracks::read_group_column(&path, &by).map_err(to_py)?;
            let labels = set.tracks.iter().map(|t| col.get(&t.id).cloned()).collect();
            Some((by, labels))
        }
    };
    fit_report(py, set, opts, groups)
}

/// The native module; python/tanglekit/__init__.py re-exports everything.
#[pymodule]
fn _tanglekit(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("TanglekitError", m.py().get_type::<TanglekitError>())?;
    m.add_class::<PyTangle>()?;
    m.add_class::<PyAnalysis>()?;
    m.add_class::<PySimulation>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(read_tangle, m)?)?;
    m.add_function(wrap_pyfunction!(analyze, m)?)?;
    m.add_function(wrap_pyfunction!(linking_number, m)?)?;
    m.add_function(wrap_pyfunction!(linking_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(tangling_index, m)?)?;
    m.add_function(wrap_pyfunction!(phase_diagram, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct_volume, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct_file, m)?)?;
    m.add_function(wrap_pyfunction!(read_volume, m)?)?;
    m.add_function(wrap_pyfunction!(voxelize, m)?)?;
    m.add_function(wrap_pyfunction!(fit_gait, m)?)?;
    m.add_function(wrap_pyfunction!(fit_gait_file, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

"""Type stubs of the native module (python/src/lib.rs); see the docstrings there."""

import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

_Path = Union[str, "os.PathLike[str]"]
_Curve = npt.ArrayLike
_F64 = npt.NDArray[np.float64]
_U64 = npt.NDArray[np.uint64]

class TanglekitError(ValueError):
    """An input tanglekit rejects; the message names the file, the place and the fix."""

class Tangle:
    """A set of worm centrelines with one radius and one length unit."""

    @staticmethod
    def from_curves(
        curves: Sequence[_Curve], worm_radius: Optional[float], units: str = "mm"
    ) -> "Tangle":
        """Make a tangle from (n_i, 3) arrays, checked as the file readers check."""
    @property
    def curves(self) -> List[_F64]:
        """Centrelines as (n_i, 3) float64 arrays: read-only views, no copy."""
    @property
    def worm_radius(self) -> Optional[float]:
        """Tube radius h in `units`, or None when unknown."""
    @property
    def units(self) -> str:
        """Length unit name: "mm", "um", "sim", "unspecified", ..."""
    @property
    def ids(self) -> List[int]:
        """Worm identifiers."""
    @property
    def labels(self) -> List[Optional[int]]:
        """Source labels (segmentation label, ...) or None."""
    @property
    def provenance(self) -> Dict[str, Any]:
        """Where the tangle came from."""
    @property
    def n_worms(self) -> int:
        """Number of worms."""
    @property
    def n_points(self) -> int:
        """Number of points over all worms."""
    def write(self, path: _Path) -> None:
        """Save in the format the extension names (.json, .csv, .mat, .vtk, .vtp)."""
    def __len__(self) -> int: ...

class Analysis:
    """The quantities of analysis.json, as numpy arrays and floats."""

    @property
    def worm_radius(self) -> float:
        """Worm radius h used."""
    @property
    def contact_radius(self) -> float:
        """Contact tube radius r."""
    @property
    def contact_radius_over_h(self) -> float:
        """r / h."""
    @property
    def n_worms(self) -> int:
        """Number of worms."""
    @property
    def n_points(self) -> int:
        """Number of points."""
    @property
    def total_contact_link_per_worm(self) -> float:
        """T_c at the contact radius."""
    @property
    def mean_degree(self) -> float:
        """<d> of the tangle graph."""
    @property
    def contact_link_per_worm(self) -> _F64:
        """Contact link per worm, (N,)."""
    @property
    def degree(self) -> _U64:
        """Tangle-graph degree per worm, (N,)."""
    @property
    def n_contacts(self) -> int:
        """Pairs in contact."""
    @property
    def tangle_graph_edges(self) -> _F64:
        """(E, 3) rows (i, j, cLk)."""
    @property
    def pair_contact_links(self) -> _F64:
        """cLk of every pair in contact."""
    @property
    def matrix_format(self) -> str:
        """"dense" or "sparse"."""
    @property
    def linking_matrix(self) -> Optional[_F64]:
        """(N, N) linking numbers; None when sparse."""
    @property
    def min_distance_matrix(self) -> Optional[_F64]:
        """(N, N) minimum distances; None when sparse."""
    @property
    def contact_link_matrix(self) -> Optional[_F64]:
        """(N, N) contact links; None when sparse."""
    @property
    def pairs(self) -> Dict[str, npt.NDArray[Any]]:
        """Computed pairs: arrays i, j, linking, min_distance."""
    @property
    def radius_sweep(self) -> Dict[str, _F64]:
        """Arrays contact_radius, total_contact_link_per_worm, mean_degree."""
    @property
    def strain_correlation(self) -> Dict[str, npt.NDArray[Any]]:
        """Strain correlation bins (NaN where a bin had too few pairs)."""
    @property
    def chirality_correlation(self) -> Dict[str, npt.NDArray[Any]]:
        """Chirality correlation bins."""
    @property
    def strain_decorrelation_distance(self) -> Optional[float]:
        """Where the strain correlation drops below the threshold."""
    @property
    def effective_radius_from_strain(self) -> Optional[float]:
        """Half the strain decorrelation distance (h_eff)."""
    @property
    def chirality_decorrelation_distance(self) -> Optional[float]:
        """Where the chirality correlation drops below the threshold."""
    @property
    def decorrelation_threshold(self) -> float:
        """Threshold of the decorrelation distances."""
    @property
    def tangle_spacing(self) -> Optional[float]:
        """Tangle spacing l; None for one worm."""
    @property
    def tangle_spacing_last_end(self) -> Optional[float]:
        """Tangle spacing from the last ends."""
    @property
    def strain(self) -> List[_F64]:
        """Bending strain per worm."""
    @property
    def chirality(self) -> List[_F64]:
        """Chirality per worm."""
    @property
    def curvature(self) -> List[_F64]:
        """Curvature per worm."""
    @property
    def torsion(self) -> List[_F64]:
        """Torsion per worm."""
    @property
    def warnings(self) -> List[str]:
        """Signs that the radius does not belong to the points."""
    def report(self) -> Dict[str, Any]:
        """analysis.json without the matrices."""
    def write(self, out: _Path) -> List[Path]:
        """Write the outputs of `tanglekit analyze --out DIR`."""
    def summary(self) -> str:
        """The CLI's terminal summary."""

def read_tangle(
    path: _Path, worm_radius: Optional[float] = None, frame: Optional[int] = None
) -> Tangle:
    """Read a tangle from .json, .csv, .mat or .vtk."""

def analyze(
    tangle: Tangle,
    contact_radius: Optional[float] = None,
    radius_sweep: Union[None, str, Tuple[float, float, int]] = None,
    dense_limit: int = 300,
    correlation_bin: Optional[float] = None,
    correlation_max: Optional[float] = None,
    min_arc_separation: float = 0.0,
    resample: Optional[float] = None,
    worm_radius: Optional[float] = None,
) -> Analysis:
    """Analyse a tangle as `tanglekit analyze` does."""

def linking_number(a: _Curve, b: _Curve) -> float:
    """Gauss linking number of two (n, 3) polylines."""

def linking_matrix(curves: Sequence[_Curve]) -> _F64:
    """(N, N) linking numbers of every pair of curves."""

def tangling_index(
    gamma: float,
    loop_number: float,
    samples: int = 2000,
    noise: float = 0.4,
    contact: float = 1.0 / 3.0,
    length: float = 25.0,
    lattice: str = "square",
    step: Optional[float] = None,
    seed: int = 1,
) -> Tuple[float, float]:
    """(T, stderr) at one gait."""

def phase_diagram(
    gammas: Sequence[float],
    loop_numbers: Sequence[float],
    samples: int = 400,
    noise: float = 0.4,
    contact: float = 1.0 / 3.0,
    length: float = 25.0,
    lattice: str = "square",
    step: Optional[float] = None,
    seed: int = 1,
) -> Tuple[_F64, _F64]:
    """(T, stderr), each (len(loop_numbers), len(gammas))."""

def reconstruct(
    volume: npt.ArrayLike,
    affine: npt.ArrayLike,
    worm_radius: Optional[float] = None,
    units: str = "mm",
    k: int = 12,
    kernel_width: float = 0.6,
    landmark_spacing: float = 0.35,
    core_fraction: float = 0.65,
    bin_width: float = 0.6,
    spacing: float = 0.5,
    iterations: int = 4,
    min_voxels: int = 30,
) -> Tuple[Tangle, Dict[str, Any]]:
    """(tangle, reconstruct.json report) from a label volume [i, j, k] and its affine."""

def reconstruct_file(
    path: _Path,
    worm_radius: Optional[float] = None,
    k: int = 12,
    kernel_width: float = 0.6,
    landmark_spacing: float = 0.35,
    core_fraction: float = 0.65,
    bin_width: float = 0.6,
    spacing: float = 0.5,
    iterations: int = 4,
    min_voxels: int = 30,
) -> Tuple[Tangle, Dict[str, Any]]:
    """(tangle, report) from a NIfTI label volume, as `tanglekit reconstruct`."""

def read_volume(path: _Path) -> Tuple[npt.NDArray[np.int64], _F64]:
    """(labels [i, j, k], 4 x 4 affine) of a NIfTI label volume."""

def voxelize(
    tangle: Tangle,
    voxel_size: Union[float, Tuple[float, float, float]],
    worm_radius: Optional[float] = None,
    noise: float = 0.0,
    seed: int = 0,
    margin: int = 2,
) -> Tuple[npt.NDArray[np.int64], _F64]:
    """(labels [i, j, k], 4 x 4 affine): tubes of radius h around the centrelines."""

def fit_gait(
    tracks: Any,
    method: str = "both",
    cutoff: Union[None, float, str] = None,
    ell: Optional[float] = None,
    pixel_size: Optional[float] = None,
    frame_interval: Optional[float] = None,
    min_frames: int = 20,
) -> Dict[str, Any]:
    """gait.json report of tracks in a DataFrame or dict of arrays."""

def fit_gait_file(
    path: _Path,
    method: str = "both",
    cutoff: Union[None, float, str] = None,
    ell: Optional[float] = None,
    pixel_size: Optional[float] = None,
    frame_interval: Optional[float] = None,
    min_frames: int = 20,
    group_by: Optional[str] = None,
) -> Dict[str, Any]:
    """gait.json report of a track file, as `tanglekit fit-gait`."""

class Simulation:
    """A finished (or stopped) simulation: the saved frames and T_c(t)."""

    @property
    def frames(self) -> Union[_F64, List[List[_F64]]]:
        """(F, N, n, 3) positions of every saved frame (a list when point counts differ)."""
    @property
    def times(self) -> _F64:
        """Simulated time of every saved frame."""
    @property
    def steps(self) -> _U64:
        """Step number of every saved frame."""
    @property
    def total_contact_link_per_worm(self) -> _F64:
        """T_c at each saved frame, at the run's contact radius h_eff."""
    @property
    def mean_degree(self) -> _F64:
        """Mean degree of the tangle graph at each saved frame."""
    @property
    def summary(self) -> Dict[str, Any]:
        """summary.json as a dict (status, parameters, final T_c, timings)."""
    @property
    def final_tangle(self) -> Tangle:
        """The last saved frame as a Tangle."""
    @property
    def units(self) -> str:
        """Length unit of the frames ("sim" or "mm")."""
    def __len__(self) -> int: ...

def simulate(
    tangle: Tangle,
    preset: str = "tangling",
    steps: Optional[int] = None,
    frames: Optional[int] = None,
    seed: Optional[int] = None,
    dt: Optional[float] = None,
    params: Optional[Dict[str, Any]] = None,
    out: Optional[_Path] = None,
    images: bool = True,
    rescale: bool = True,
    callback: Optional[Any] = None,
) -> Simulation:
    """Simulate active worms from `tangle` as `tanglekit simulate`; a true callback return stops the run."""

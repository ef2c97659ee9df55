"""tanglekit from Python: the tanglekit Rust library with numpy arrays in and out.

The numbers are computed by the same Rust code as the ``tanglekit`` command line, with
the same defaults, so a notebook and the CLI agree to the last bit on the same input.
Long computations release the GIL. Errors are ``TanglekitError`` (a ``ValueError``)
or ``OSError``, and their messages name the file or argument, the place and the fix.

Example::

    import tanglekit as tk
    t = tk.read_tangle("fixtures/example_tangle.json")
    a = tk.analyze(t)
    print(a.total_contact_link_per_worm, a.mean_degree)
"""

from ._tanglekit import (
    Analysis,
    Simulation,
    Tangle,
    TanglekitError,
    __version__,
    analyze,
    fit_gait,
    fit_gait_file,
    linking_matrix,
    linking_number,
    phase_diagram,
    read_tangle,
    read_volume,
    reconstruct,
    reconstruct_file,
    simulate,
    tangling_index,
    voxelize,
)

__all__ = [
    "Analysis",
    "Simulation",
    "Tangle",
    "TanglekitError",
    "__version__",
    "analyze",
    "fit_gait",
    "fit_gait_file",
    "linking_matrix",
    "linking_number",
    "phase_diagram",
    "read_tangle",
    "read_volume",
    "reconstruct",
    "reconstruct_file",
    "simulate",
    "tangling_index",
    "voxelize",
]

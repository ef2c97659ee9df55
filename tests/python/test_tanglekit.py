"""The Python package against the CLI built from the same tree.

The point of the binding is that a notebook gets the CLI's numbers, so the comparisons
are exact (==, not isclose): both sides run the same Rust code, and analysis.json is
written with round-trip floats, so any difference is a bug in the binding.
Run through tests/python/run.sh, which sets TANGLEKIT_BIN.
"""

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tanglekit as tk

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "fixtures" / "example_tangle.json"
REFERENCE_21 = ROOT.parent / "shared" / "reference" / "21_worms_tangled_IC.mat"


def cli():
    """The tanglekit binary: $TANGLEKIT_BIN, else target/release/tanglekit."""
    b = os.environ.get("TANGLEKIT_BIN") or str(ROOT / "target" / "release" / "tanglekit")
    if not Path(b).exists():
        pytest.fail(f"{b} does not exist: run `cargo build --release` or tests/python/run.sh")
    return b


def run_cli(*args):
    r = subprocess.run([cli(), *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, f"tanglekit {' '.join(map(str, args))} failed:\n{r.stderr}"
    return r.stdout


@pytest.fixture(scope="module")
def cli_example(tmp_path_factory):
    out = tmp_path_factory.mktemp("analyze")
    run_cli("analyze", EXAMPLE, "--out", out)
    return json.loads((out / "analysis.json").read_text())


@pytest.fixture(scope="module")
def py_example():
    return tk.analyze(tk.read_tangle(EXAMPLE))


def same(a, b):
    """Bitwise equality of float arrays (NaN equal to NaN)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


# --- Tangle ----------------------------------------------------------------------


def test_read_tangle_matches_file():
    t = tk.read_tangle(EXAMPLE)
    raw = json.loads(EXAMPLE.read_text())
    assert t.worm_radius == raw["worm_radius"]
    assert t.units == raw["units"] == "mm"
    assert len(t) == t.n_worms == len(raw["worms"])
    for c, w in zip(t.curves, raw["worms"]):
        assert c.dtype == np.float64 and c.shape == (len(w["points"]), 3)
        assert same(c, w["points"])


def test_curves_are_read_only_views_that_outlive_the_name():
    import gc

    t = tk.read_tangle(EXAMPLE)
    a, b = t.curves[0], t.curves[0]
    assert np.shares_memory(a, b), "curves were copied"
    assert not a.flags.writeable
    with pytest.raises(ValueError):
        a[0, 0] = 1.0
    want = np.array(a)
    del t
    gc.collect()
    assert same(a, want)  # the array keeps its tangle alive
    c = np.array(a)
    c[0, 0] += 1.0  # a copy is writable and leaves the tangle alone
    assert same(b, want)


def test_from_curves_and_write_round_trip(tmp_path):
    t = tk.read_tangle(EXAMPLE)
    u = tk.Tangle.from_curves(t.curves, t.worm_radius, units="mm")
    assert u.units == "mm" and u.worm_radius == t.worm_radius
    for a, b in zip(t.curves, u.curves):
        assert same(a, b)
    for ext in ("json", "csv", "vtk"):
        p = tmp_path / f"t.{ext}"
        u.write(p)
        back = tk.read_tangle(p, worm_radius=t.worm_radius)
        assert back.n_worms == u.n_worms
        for a, b in zip(u.curves, back.curves):
            assert np.allclose(a, b, rtol=1e-12, atol=0)
    # JSON keeps every bit.
    back = tk.read_tangle(tmp_path / "t.json")
    for a, b in zip(u.curves, back.curves):
        assert same(a, b)


def test_from_curves_accepts_lists_and_ints_and_sim_units():
    t = tk.Tangle.from_curves([[[0, 0, 0], [1, 0, 0], [2, 1, 0]]], 0.3, units="sim")
    assert t.units == "sim"
    assert t.curves[0].dtype == np.float64
    assert t.worm_radius == 0.3


def test_from_curves_same_analysis_as_file(cli_example):
    t = tk.read_tangle(EXAMPLE)
    a = tk.analyze(tk.Tangle.from_curves(t.curves, t.worm_radius))
    assert a.total_contact_link_per_worm == cli_example["total_contact_link_per_worm"]
    assert same(a.linking_matrix, cli_example["linking_matrix"])


# --- analyze against the CLI -----------------------------------------------------


def test_analyze_scalars_match_cli(py_example, cli_example):
    a, j = py_example, cli_example
    for key in (
        "worm_radius",
        "contact_radius",
        "contact_radius_over_h",
        "total_contact_link_per_worm",
        "mean_degree",
        "n_worms",
        "n_points",
        "n_contacts",
        "decorrelation_threshold",
        "tangle_spacing",
        "tangle_spacing_last_end",
        "strain_decorrelation_distance",
        "effective_radius_from_strain",
        "chirality_decorrelation_distance",
    ):
        assert getattr(a, key) == j.get(key), key
    assert a.warnings == j["warnings"]
    assert a.matrix_format == j["matrix_format"] == "dense"


def test_analyze_arrays_match_cli(py_example, cli_example):
    a, j = py_example, cli_example
    assert same(a.linking_matrix, j["linking_matrix"])
    assert same(a.min_distance_matrix, j["min_distance_matrix"])
    assert same(a.contact_link_matrix, j["contact_link_matrix"])
    assert same(a.contact_link_per_worm, j["contact_link_per_worm"])
    assert a.degree.tolist() == j["degree"]
    assert same(a.pair_contact_links, j["pair_contact_links"])
    assert same(a.tangle_graph_edges, np.array(j["tangle_graph_edges"]).reshape(-1, 3))
    for key in ("contact_radius", "total_contact_link_per_worm", "mean_degree"):
        assert same(a.radius_sweep[key], [p[key] for p in j["radius_sweep"]]), key
    for name in ("strain_correlation", "chirality_correlation"):
        bins = j[name]
        got = getattr(a, name)
        for key in ("distance", "lo", "hi", "correlation", "intra_correlation", "inter_correlation"):
            want = [b.get(key, math.nan) for b in bins]
            assert same(got[key], want), (name, key)
        for key in ("pairs", "intra_pairs", "inter_pairs"):
            assert got[key].tolist() == [b[key] for b in bins], (name, key)


def test_report_is_analysis_json_without_matrices(py_example, cli_example):
    r = py_example.report()
    for k, v in r.items():
        if k == "provenance":
            continue
        assert cli_example[k] == v, k


def test_analyze_options_match_cli(tmp_path):
    out = tmp_path / "a"
    run_cli(
        "analyze", EXAMPLE, "--out", out, "--contact-radius", "0.4",
        "--radius-sweep", "0.1:0.6:6", "--correlation-bin", "0.1", "--resample", "0.2",
    )
    j = json.loads((out / "analysis.json").read_text())
    t = tk.read_tangle(EXAMPLE)
    for sweep in ("0.1:0.6:6", (0.1, 0.6, 6)):
        a = tk.analyze(t, contact_radius=0.4, radius_sweep=sweep, correlation_bin=0.1, resample=0.2)
        assert a.total_contact_link_per_worm == j["total_contact_link_per_worm"]
        assert a.mean_degree == j["mean_degree"]
        assert same(a.radius_sweep["total_contact_link_per_worm"],
                    [p["total_contact_link_per_worm"] for p in j["radius_sweep"]])
        assert same(a.strain_correlation["correlation"],
                    [b.get("correlation", math.nan) for b in j["strain_correlation"]])


def test_analysis_write_gives_cli_json(tmp_path, py_example, cli_example):
    files = py_example.write(tmp_path / "py")
    assert any(str(f).endswith("analysis.json") for f in files)
    j = json.loads((tmp_path / "py" / "analysis.json").read_text())
    j.pop("provenance")
    want = dict(cli_example)
    want.pop("provenance")
    assert j == want


def test_sparse_analysis_has_no_matrices():
    a = tk.analyze(tk.read_tangle(EXAMPLE), dense_limit=1)
    assert a.matrix_format == "sparse"
    assert a.linking_matrix is None and a.contact_link_matrix is None
    d = tk.analyze(tk.read_tangle(EXAMPLE))
    assert a.total_contact_link_per_worm == d.total_contact_link_per_worm


def test_reference_figure_21_worms():
    if not REFERENCE_21.exists():
        msg = f"{REFERENCE_21} is absent: the reference T_c 5.81, <d> 5.14 check is skipped"
        print(msg)
        pytest.skip(msg)
    h = 0.3
    a = tk.analyze(tk.read_tangle(REFERENCE_21, worm_radius=h), contact_radius=1.25 * h)
    assert round(a.total_contact_link_per_worm, 2) == 5.81
    assert round(a.mean_degree, 2) == 5.14


# --- linking numbers on plain arrays ---------------------------------------------


def circle(center, normal_axis, n=200):
    s = np.linspace(0, 2 * np.pi, n)
    c = np.stack([np.cos(s), np.sin(s), np.zeros_like(s)], axis=1)
    if normal_axis == "y":
        c = c[:, [0, 2, 1]]
    return c + np.asarray(center, dtype=float)


def test_linking_number_hopf_link():
    a = circle([0, 0, 0], "z")
    b = circle([1, 0, 0], "y")
    lk = tk.linking_number(a, b)
    assert abs(abs(lk) - 1.0) < 1e-9
    assert abs(tk.linking_number(a, circle([5, 0, 0], "y"))) < 1e-9


def test_linking_matrix_matches_analysis(py_example):
    m = tk.linking_matrix(tk.read_tangle(EXAMPLE).curves)
    assert np.allclose(m, py_example.linking_matrix, rtol=0, atol=1e-12)
    assert np.array_equal(m, m.T) and not np.diag(m).any()


# --- mean field against the CLI --------------------------------------------------


def test_tangling_index_matches_cli():
    j = json.loads(run_cli("tangling-index", "--gamma", "1.5", "--loop-number", "2", "--samples", "300", "--seed", "7"))
    t, se = tk.tangling_index(1.5, 2.0, samples=300, seed=7)
    assert (t, se) == (j["tangling_index"], j["stderr"])


def test_phase_diagram_matches_cli(tmp_path):
    run_cli(
        "phase-diagram", "--gamma", "0.5:2:3", "--loop-number", "1:4:2", "--linear",
        "--samples", "40", "--out", tmp_path,
    )
    rows = list(csv.DictReader((tmp_path / "phase.csv").open()))
    gammas = sorted({float(r["gamma"]) for r in rows})
    loops = sorted({float(r["loop_number"]) for r in rows})
    t, se = tk.phase_diagram(gammas, loops, samples=40)
    assert t.shape == se.shape == (len(loops), len(gammas))
    for k, r in enumerate(rows):
        j, i = divmod(k, len(gammas))
        assert float(r["gamma"]) == gammas[i] and float(r["loop_number"]) == loops[j]
        assert t[j, i] == float(r["tangling_index"])
        assert se[j, i] == float(r["stderr"])


# --- errors carry the library's messages -----------------------------------------


def test_missing_file_names_the_file(tmp_path):
    p = tmp_path / "nowhere.json"
    with pytest.raises(OSError, match="nowhere.json"):
        tk.read_tangle(p)


def test_bad_file_names_the_file(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{"format": "tanglekit-tangle", "worms": [')
    with pytest.raises(tk.TanglekitError, match="broken.json"):
        tk.read_tangle(p)
    q = tmp_path / "volume.nii.gz"
    q.write_bytes(b"")
    with pytest.raises(tk.TanglekitError, match="reconstruct"):
        tk.read_tangle(q)


def test_bad_curves_name_the_curve():
    good = [[0, 0, 0], [1, 0, 0], [2, 1, 0]]
    with pytest.raises(tk.TanglekitError, match=r"curves\[1\].*\(n, 3\)"):
        tk.Tangle.from_curves([good, [[0, 0], [1, 1], [2, 2]]], 0.1)
    with pytest.raises(tk.TanglekitError, match="repeated point"):
        tk.Tangle.from_curves([good, [[0, 0, 1], [0, 0, 1], [2, 2, 2]]], 0.1)
    with pytest.raises(ValueError, match="worm radius"):
        tk.analyze(tk.Tangle.from_curves([good], None))


def test_bad_options_say_what_to_write():
    t = tk.read_tangle(EXAMPLE)
    with pytest.raises(tk.TanglekitError, match="START:STOP:COUNT"):
        tk.analyze(t, radius_sweep="1:2")
    with pytest.raises(tk.TanglekitError, match="square or triangular"):
        tk.tangling_index(1.0, 1.0, lattice="hex-ish")


def test_docstrings_everywhere():
    for name in tk.__all__:
        obj = getattr(tk, name)
        if callable(obj):
            assert obj.__doc__, name
    for cls in (tk.Tangle, tk.Analysis, tk.Simulation):
        for attr, v in vars(cls).items():
            if not attr.startswith("_"):
                assert getattr(v, "__doc__", None), f"{cls.__name__}.{attr}"


def test_stubs_ship_with_the_package():
    pkg = Path(tk.__file__).parent
    assert (pkg / "py.typed").exists()
    assert (pkg / "_tanglekit.pyi").exists()


# --- reconstruction from numpy volumes -------------------------------------------


@pytest.fixture(scope="module")
def cli_volume(tmp_path_factory):
    d = tmp_path_factory.mktemp("volume")
    vol = d / "vol.nii.gz"
    run_cli("voxelize", EXAMPLE, "--voxel-size", "0.1", "--out", vol)
    run_cli("reconstruct", vol, "--out", d / "rec", "--no-analysis")
    return vol, tk.read_tangle(d / "rec" / "tangle.json"), json.loads((d / "rec" / "reconstruct.json").read_text())


def test_voxelize_matches_cli_volume(cli_volume):
    vol, _, _ = cli_volume
    labels, affine = tk.read_volume(vol)
    mine, my_affine = tk.voxelize(tk.read_tangle(EXAMPLE), 0.1)
    assert labels.shape == mine.shape and labels.dtype == np.int64
    assert np.array_equal(labels, mine)
    # NIfTI stores the affine in float32.
    assert np.allclose(affine, my_affine, rtol=1e-6, atol=1e-6)


def test_reconstruct_numpy_volume_matches_cli(cli_volume):
    vol, want, report = cli_volume
    labels, affine = tk.read_volume(vol)
    got, rep = tk.reconstruct(labels, affine)
    assert got.n_worms == want.n_worms
    assert got.worm_radius == want.worm_radius == report["worm_radius"]
    for a, b in zip(got.curves, want.curves):
        assert same(a, b)
    assert rep["n_worms"] == report["n_worms"]
    # from a file, the report is the CLI's (the file name included)
    got2, rep2 = tk.reconstruct_file(vol)
    for a, b in zip(got2.curves, want.curves):
        assert same(a, b)
    assert rep2 == report


def test_reconstruct_rejects_intensities_and_bad_affines():
    v = np.zeros((8, 8, 8))
    v[2, 3, 4] = 0.5
    with pytest.raises(tk.TanglekitError, match=r"volume\[2, 3, 4\] = 0.5 is not an integer label"):
        tk.reconstruct(v, np.eye(4))
    with pytest.raises(tk.TanglekitError, match="4 x 4"):
        tk.reconstruct(v, np.eye(3))
    with pytest.raises(tk.TanglekitError, match="background"):
        tk.reconstruct(np.zeros((4, 4, 4)), np.eye(4))


def test_pipeline_example_runs(tmp_path):
    ex = ROOT / "examples" / "python" / "pipeline.py"
    r = subprocess.run([os.environ.get("PYTHON_FOR_EXAMPLES", sys.executable), str(ex), str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "T_c" in r.stdout


# --- gait fitting ----------------------------------------------------------------


@pytest.fixture(scope="module")
def cli_gait(tmp_path_factory):
    d = tmp_path_factory.mktemp("gait")
    tracks = d / "tracks.csv"
    run_cli(
        "synth-tracks", "--alpha", "0.8", "--lambda", "0.19", "--speed", "3", "--rot-noise", "0.08",
        "--pos-noise", "0.003", "--fps", "30", "--duration", "60", "--count", "3", "--seed", "3",
        "--out", tracks,
    )
    run_cli("fit-gait", tracks, "--out", d / "out", "--cutoff", "1.5s", "--ell", "1.5")
    return tracks, json.loads((d / "out" / "gait.json").read_text())


def test_fit_gait_file_matches_cli(cli_gait):
    tracks, want = cli_gait
    got = tk.fit_gait_file(tracks, cutoff="1.5s", ell=1.5)
    assert got == want


def test_fit_gait_table_matches_cli(cli_gait):
    tracks, want = cli_gait
    rows = list(csv.reader(tracks.open()))
    head = rows[0]
    cols = {k: [] for k in ("TRACK_ID", "POSITION_X", "POSITION_Y", "POSITION_T")}
    for r in rows[1:]:
        try:
            float(r[head.index("TRACK_ID")])
        except ValueError:
            continue  # TrackMate's name / unit rows
        for k in cols:
            cols[k].append(float(r[head.index(k)]))
    table = {k: np.array(v) for k, v in cols.items()}
    got = tk.fit_gait(table, cutoff=1.5, ell=1.5)
    assert len(got["tracks"]) == len(want["tracks"]) == 3
    for g, w in zip(got["tracks"], want["tracks"]):
        for key in ("track_id", "n_spots", "paper", "likelihood"):
            assert g.get(key) == w.get(key), key


def test_fit_gait_errors_name_the_column():
    with pytest.raises(tk.TanglekitError, match="rows"):
        tk.fit_gait({"track": np.zeros(3), "t": np.zeros(2), "x": np.zeros(3), "y": np.zeros(3)})
    with pytest.raises(tk.TanglekitError, match="paper, likelihood or both"):
        tk.fit_gait({"track": [0], "t": [0], "x": [0], "y": [0]}, method="guess")


def test_gil_is_released_during_analyze():
    import threading

    t = tk.read_tangle(EXAMPLE)
    count, stop = [0], [False]

    def spin():
        while not stop[0]:
            count[0] += 1

    th = threading.Thread(target=spin)
    th.start()
    before = count[0]
    for _ in range(5):
        tk.analyze(t)
    after = count[0]
    stop[0] = True
    th.join()
    assert after > before, "no Python thread ran while analyze worked: the GIL was held"


# --- simulation ------------------------------------------------------------------

EIGHT = ROOT.parent / "shared" / "reference" / "8_worms.mat"


def sim_start():
    if not EIGHT.exists():
        if os.environ.get("TANGLEKIT_REQUIRE_REFERENCE"):
            pytest.fail(f"{EIGHT} is missing")
        pytest.skip(f"{EIGHT} is missing (../shared/reference)")
    return tk.read_tangle(EIGHT)


@pytest.fixture(scope="module")
def cli_sim(tmp_path_factory):
    sim_start()
    d = tmp_path_factory.mktemp("sim")
    run_cli("simulate", "--from-tangle", EIGHT, "--out", d / "cli", "--steps", "300", "--frames", "6",
            "--seed", "3", "--no-images")
    return d


def read_contact_csv(path):
    rows = list(csv.DictReader(path.open()))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_simulate_matches_cli(cli_sim, tmp_path):
    t = sim_start()
    s = tk.simulate(t, steps=300, frames=6, seed=3, out=tmp_path / "py", images=False)
    assert s.summary["status"] == "finished" and len(s) == 7
    for name in ("final.json", "contact_link.csv"):
        assert (tmp_path / "py" / name).read_bytes() == (cli_sim / "cli" / name).read_bytes(), name
    c = read_contact_csv(cli_sim / "cli" / "contact_link.csv")
    assert same(s.steps, c["step"]) and same(s.total_contact_link_per_worm, c["total_contact_link_per_worm"])
    assert same(s.times, c["time"])
    # The frames are the CLI's frame files, to the last bit.
    f = s.frames
    assert f.ndim == 4 and f.shape[0] == 7 and f.shape[3] == 3
    last = tk.read_tangle(cli_sim / "cli" / "final.json")
    for a, b in zip(f[-1], last.curves):
        assert same(a, b)
    first = tk.read_tangle(cli_sim / "cli" / "frames" / "frame_0000.json")
    for a, b in zip(f[0], first.curves):
        assert same(a, b)
    # Without out, nothing is written and the numbers are the same.
    s2 = tk.simulate(t, steps=300, frames=6, seed=3)
    assert same(s2.frames, f) and same(s2.total_contact_link_per_worm, s.total_contact_link_per_worm)
    assert s2.final_tangle.n_worms == last.n_worms


def test_simulate_callback_sees_frames_and_stops():
    t = sim_start()
    seen = []

    def cb(frame):
        seen.append((frame["index"], frame["step"], frame["total_contact_link_per_worm"]))
        assert len(frame["curves"]) == t.n_worms and frame["curves"][0].shape[1] == 3
        return frame["index"] == 2

    s = tk.simulate(t, steps=300, frames=6, seed=3, callback=cb)
    assert [i for i, _, _ in seen] == [0, 1, 2]
    assert s.summary["status"] == "stopped" and len(s) == 3
    assert list(s.steps) == [st for _, st, _ in seen] == [0, 50, 100]
    full = tk.simulate(t, steps=300, frames=6, seed=3)
    assert same(s.frames, full.frames[:3])
    assert same(s.total_contact_link_per_worm, [tc for _, _, tc in seen])


def test_simulate_callback_exception_is_raised():
    t = sim_start()

    class Boom(Exception):
        pass

    def cb(frame):
        if frame["index"] == 1:
            raise Boom("stop here")

    with pytest.raises(Boom, match="stop here"):
        tk.simulate(t, steps=300, frames=6, seed=3, callback=cb)


def test_simulate_bad_params_name_the_key():
    t = sim_start()
    with pytest.raises(tk.TanglekitError, match="params"):
        tk.simulate(t, steps=10, params={"e": "big"})
    with pytest.raises(tk.TanglekitError, match="preset"):
        tk.simulate(t, preset="fast")

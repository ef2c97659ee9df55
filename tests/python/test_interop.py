"""The package with the libraries a notebook already uses: nibabel for volumes, pandas
for TrackMate tables.

tests/python/run.sh installs both into its venv; outside it they are skipped, unless
TANGLEKIT_REQUIRE_REFERENCE is set (as in CI), where a missing one is a failure.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

import tanglekit as tk
from test_tanglekit import EXAMPLE, run_cli, same


def need(name):
    try:
        return __import__(name)
    except ImportError:
        if os.environ.get("TANGLEKIT_REQUIRE_REFERENCE"):
            pytest.fail(f"{name} is not installed; tests/python/run.sh installs it")
        pytest.skip(f"{name} is not installed (tests/python/run.sh installs it)")


# --- nibabel ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli_nifti(tmp_path_factory):
    d = tmp_path_factory.mktemp("nib")
    vol = d / "vol.nii.gz"
    run_cli("voxelize", EXAMPLE, "--voxel-size", "0.1", "--out", vol)
    run_cli("reconstruct", vol, "--out", d / "rec", "--no-analysis")
    rec = json.loads((d / "rec" / "reconstruct.json").read_text())
    return vol, tk.read_tangle(d / "rec" / "tangle.json"), rec


def test_nibabel_volume_reconstructs_as_the_cli(cli_nifti):
    nib = need("nibabel")
    vol, want, rec = cli_nifti
    img = nib.load(str(vol))
    # What a notebook has: float64 data from get_fdata() and nibabel's affine.
    got, rep = tk.reconstruct(img.get_fdata(), img.affine)
    assert rep["n_worms"] == rec["n_worms"] == want.n_worms
    assert got.worm_radius == want.worm_radius
    for a, b in zip(got.curves, want.curves):
        assert same(a, b)


def test_nibabel_written_oblique_file_reads_like_its_array(tmp_path):
    nib = need("nibabel")
    labels, affine = tk.voxelize(tk.read_tangle(EXAMPLE), 0.1)
    # A rotated, shifted sform with int16 labels, as a segmentation tool saves it.
    c, s = np.cos(0.4), np.sin(0.4)
    rot = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    oblique = rot @ affine
    oblique[:3, 3] += [5.0, -2.0, 1.0]
    img = nib.Nifti1Image(labels.astype(np.int16), oblique)
    path = tmp_path / "oblique.nii.gz"
    nib.save(img, str(path))
    from_file, rep_file = tk.reconstruct_file(path)
    back = nib.load(str(path))
    from_array, rep_array = tk.reconstruct(back.get_fdata(), back.affine)
    assert rep_file["n_worms"] == rep_array["n_worms"] == from_file.n_worms
    for a, b in zip(from_file.curves, from_array.curves):
        assert same(a, b)
    # The worms sit where the sform puts them: on the rotated and shifted truth, to
    # within the reconstruction's error (a transposed or ignored affine is off by mm).
    truth = tk.read_tangle(EXAMPLE)
    h = truth.worm_radius
    for c, want in zip(from_file.curves, truth.curves):
        want = want @ rot[:3, :3].T + [5.0, -2.0, 1.0]
        dense = np.array([a + (b - a) * s for a, b in zip(want[:-1], want[1:])
                          for s in np.linspace(0.0, 1.0, 8, endpoint=False)] + [want[-1]])
        d = np.min(np.linalg.norm(c[:, None, :] - dense[None, :, :], axis=2), axis=1)
        assert np.sqrt(np.mean(d**2)) < 0.3 * h, np.sqrt(np.mean(d**2)) / h


def test_nibabel_intensity_image_is_refused_with_a_short_message():
    nib = need("nibabel")
    rng = np.random.default_rng(7)
    data = rng.normal(100.0, 20.0, size=(20, 20, 20))
    img = nib.Nifti1Image(data, np.diag([0.5, 0.5, 0.5, 1.0]))
    with pytest.raises(tk.TanglekitError) as e:
        tk.reconstruct(img.get_fdata(), img.affine)
    msg = str(e.value)
    assert "not an integer label" in msg and len(msg) < 600, msg


# --- pandas ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli_tracks(tmp_path_factory):
    d = tmp_path_factory.mktemp("pd")
    tracks = d / "tracks.csv"
    run_cli(
        "synth-tracks", "--alpha", "0.8", "--lambda", "0.19", "--speed", "3", "--rot-noise", "0.08",
        "--fps", "30", "--duration", "40", "--count", "3", "--seed", "5", "--out", tracks,
    )
    run_cli("fit-gait", tracks, "--out", d / "out", "--ell", "1.5")
    gait = json.loads((d / "out" / "gait.json").read_text())
    return tracks, gait, d / "out" / "gait.csv"


def test_pandas_trackmate_table_fits_as_the_cli(cli_tracks):
    pd = need("pandas")
    tracks, want, _ = cli_tracks
    # TrackMate's spots CSV as pandas reads it: its name and unit rows skipped, text
    # columns (LABEL) left in the frame.
    df = pd.read_csv(tracks, skiprows=[1, 2, 3])
    assert df["LABEL"].dtype != np.float64
    got = tk.fit_gait(df, ell=1.5)
    assert len(got["tracks"]) == len(want["tracks"]) == 3
    for g, w in zip(got["tracks"], want["tracks"]):
        for key in ("track_id", "n_spots", "paper", "likelihood", "verdict"):
            assert g.get(key) == w.get(key), key
    assert got["summary"] == want["summary"]


def test_pandas_table_with_unit_rows_says_how_to_read_it(cli_tracks):
    pd = need("pandas")
    tracks, _, _ = cli_tracks
    df = pd.read_csv(tracks)  # the three header rows become text in every column
    with pytest.raises(tk.TanglekitError, match=r"skiprows=\[1, 2, 3\]"):
        tk.fit_gait(df)


def test_report_tracks_become_the_cli_table(cli_tracks):
    pd = need("pandas")
    tracks, want, gait_csv = cli_tracks
    rows = pd.json_normalize(want["tracks"])
    table = pd.read_csv(gait_csv)
    # One row per track and method in gait.csv; the report holds one entry per track.
    assert len(rows) == 3
    ids = sorted(set(table["track_id"]))
    assert ids == sorted(rows["track_id"])
    lik = table[table["method"] == "likelihood"].set_index("track_id")
    for _, r in rows.iterrows():
        a = r.get("likelihood.alpha")
        if a is None or (isinstance(a, float) and np.isnan(a)):
            continue
        # gait.csv rounds to 6 decimals
        assert lik.loc[r["track_id"], "alpha"] == pytest.approx(a, abs=6e-7)
        assert lik.loc[r["track_id"], "speed"] == pytest.approx(r["likelihood.speed"], abs=6e-7)

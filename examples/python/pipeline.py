"""The paper's pipeline from Python, on the bundled example tangle.

Voxelize the centrelines into a label volume (what a segmented ultrasound scan gives),
reconstruct the centrelines from that numpy volume, analyze the result, and draw
T_c(r) and <d>(r) (main text Fig. 2F) with matplotlib when it is installed.
A real scan comes in the same way: ``img = nibabel.load(path)`` then
``tk.reconstruct(img.get_fdata(), img.affine)``.

    python examples/python/pipeline.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np

import tanglekit as tk

root = Path(__file__).resolve().parents[2]
out = Path(sys.argv[1]) if len(sys.argv) > 1 else root / "out" / "python-pipeline"
out.mkdir(parents=True, exist_ok=True)

truth = tk.read_tangle(root / "fixtures" / "example_tangle.json")
volume, affine = tk.voxelize(truth, voxel_size=truth.worm_radius / 2.5)
print(f"volume {volume.shape}, {np.count_nonzero(volume)} foreground voxels, {volume.max()} labels")

tangle, report = tk.reconstruct(volume, affine)
print(f"reconstructed {tangle.n_worms} worms, h = {tangle.worm_radius:.4f} ({report['worm_radius_source']})")
for w in report["warnings"]:
    print("warning:", w)
tangle.write(out / "tangle.json")

a = tk.analyze(tangle)
print(f"T_c = {a.total_contact_link_per_worm:.3f}, <d> = {a.mean_degree:.3f} at r = {a.contact_radius_over_h:.2f} h")
t = tk.analyze(truth)
print(f"(original centrelines: T_c = {t.total_contact_link_per_worm:.3f}, <d> = {t.mean_degree:.3f})")

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib is not installed: figure skipped (pip install matplotlib)")
else:
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for res, name in ((a, "reconstructed"), (t, "original")):
        s = res.radius_sweep
        r = s["contact_radius"] / res.worm_radius
        ax.plot(r, s["total_contact_link_per_worm"], label=f"T_c {name}")
        ax.plot(r, s["mean_degree"], "--", label=f"<d> {name}")
    ax.set_xlabel("tube radius r / h")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "contact_link_vs_radius.png", dpi=120)
    print("wrote", out / "contact_link_vs_radius.png")

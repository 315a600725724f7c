"""
A study on a Dask cluster
=========================

`run_study` (and ``cbopt study run --executor dask``) can spread a study's chunks over a
Dask cluster. Given a scheduler address (``--scheduler tcp://host:8786``) it joins an
existing cluster; here the cluster is a `dask.distributed.LocalCluster` of
single-threaded worker processes started by this script, as a cluster on other machines
would be. Every worker builds its own CasADi objects (they are never shared between
threads). The study: Prop 4.1's branch agent over a small grid of bearing angles.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from dask.distributed import LocalCluster

from cbopt.study import collect, load_study, plan_study, run_study

STUDY = """
name = "prop41-dask"
task = "stability"
metrics = ["pure_shape_k1.verdict", "pure_shape_k1.max_real"]

[fixed]
graph = "1>2,2>1,3>1"
var.d = "pi/6"
alpha = { 1 = "(s + d)/2", 2 = "(s - d)/2" }

[sweep.grid]
var.s = "linspace(0, 2*pi, 17)"
alpha.3 = "linspace(-pi, pi, 17)"
"""
COLORS = {"stable": "tab:green", "unstable": "tab:red", "marginal": "gold", "absent": "0.85"}


def run_on_a_cluster(folder: Path):
    """Start a two-worker local cluster, run the study on it, stop the cluster."""
    (folder / "study.toml").write_text(STUDY)
    spec = load_study(folder / "study.toml")
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address  # what --scheduler takes
        summary = run_study(
            spec, results=folder, executor="dask", scheduler=address, progress=False
        )
    print(f"{summary.done} cases on {summary.workers} Dask workers ({summary.executor})")
    return spec


def draw(spec, folder: Path) -> None:
    """The stored verdicts with the closed-form boundary 2cos(a1 + a2 - a3) + cos(a3) = 0."""
    records = collect(plan_study(spec), folder)["main"]
    s = np.array([r.params["var.s"] for r in records])
    a3 = np.array([r.params["alpha.3"] for r in records])
    verdict = np.array([r.flat["pure_shape_k1.verdict"] for r in records])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for name, color in COLORS.items():
        pick = verdict == name
        ax.scatter(s[pick], a3[pick], c=color, s=28, marker="s", label=f"{name} ({pick.sum()})")
    ss, aa = np.meshgrid(np.linspace(0, 2 * np.pi, 300), np.linspace(-np.pi, np.pi, 300))
    ax.contour(ss, aa, 2 * np.cos(ss - aa) + np.cos(aa), [0.0], colors="k")
    ax.set_xlabel("alpha1 + alpha2 (rad)")
    ax.set_ylabel("alpha3 (rad)")
    ax.legend(loc="upper left", fontsize=8, ncols=2)
    ax.set_title("Prop 4.1 on a Dask cluster")
    fig.tight_layout()


# %%
# Dask's worker processes re-import this script, so the work runs only in the main one.
if __name__ == "__main__":
    tmp = Path(tempfile.mkdtemp(prefix="cbopt-dask-"))
    draw(run_on_a_cluster(tmp), tmp)

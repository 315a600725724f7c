"""
A Monte-Carlo basin study, read back with pandas
================================================

How often does a generic random start end on Fig 2b's circling equilibrium, and how
often in a collision? A study file sweeps the seed of the random start; cbopt plans the
cases (each with a stable id), runs them on all cores, stores each finished case in an
SQLite store, and exports a flat table per part that pandas reads directly. Everything is
written into a temporary folder. (This example runs the cases in this process,
``executor="serial"``; the default ``"process"`` uses every core, and a script that uses
it must guard its entry point with ``if __name__ == "__main__":``, as worker processes
re-import it.)
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from cbopt.study import export_study, load_study, run_study

STUDY = """
name = "basin"
task = "simulate"
metrics = ["outcome", "status", "t_end", "collision.time"]

[fixed]
graph = "1>2,2>3,3>1,4>1"
t_final = 40
start = "random"

[parts.fig2b.fixed]
alpha = ["pi/3", "pi/4", "5*pi/12", "pi/6"]

[parts.fig2b.sweep.random]
n = 12
sampler_seed = 2024
seed = "integers(0, 1000000000)"

[parts.fig2d.fixed]
alpha = ["pi/3", "7*pi/12", "pi/12", "pi/2"]

[parts.fig2d.sweep.random]
n = 12
sampler_seed = 2025
seed = "integers(0, 1000000000)"
"""

tmp = Path(tempfile.mkdtemp(prefix="cbopt-basin-"))
(tmp / "basin.toml").write_text(STUDY)
spec = load_study(tmp / "basin.toml")
summary = run_study(spec, results=tmp / "results", executor="serial", progress=False)
print(f"{summary.done} done, {summary.failed} failed in {summary.elapsed:.1f} s")

# %%
# Rerunning skips every stored case (the ids are hashes of the resolved parameters):
again = run_study(spec, results=tmp / "results", executor="serial", progress=False)
print(f"rerun: {again.ran} ran, {again.skipped} already stored")

# %%
# One parquet file per part; columns are the case id, the resolved parameters and the
# chosen metrics.
frames = [pd.read_parquet(p) for p in export_study(spec, "parquet", tmp / "results")]
df = pd.concat(frames, ignore_index=True)
print(df[["part", "seed", "outcome", "status", "t_end"]].head(8).to_string(index=False))
counts = df.groupby(["part", "outcome"]).size().unstack(fill_value=0)
print(counts)

ax = counts.plot.bar(figsize=(6, 3.5), rot=0)
ax.set_ylabel("cases")
ax.set_title("outcomes of generic random starts (t = 40)")
plt.tight_layout()

"""Monte Carlo campaigns: many seeded flights of the paper's missions under varied starts,
disturbances, links and gains, on all cores or a Dask cluster, with one table and a report.

One job per module:

* `config`: the campaign file (pydantic) and its missions; `factors`: what can be varied;
* `design`: grid, random and Latin-hypercube points; `layouts`: start layouts;
* `cases`: each case as self-contained data, its stable seed and id;
* `worker`: flying one case (a worker's task, and ``--case``'s replay); `outcomes`: its row;
* `cluster`: Dask (local cluster or remote scheduler), one retry per case;
* `store`: one file per finished case, the table (CSV, Parquet); `progress`: the progress line;
* `grouping` and `report`: report.md and its PNGs; `runner`: all of it in order;
  `library`: the shipped campaigns.

See docs/campaigns.md.
"""

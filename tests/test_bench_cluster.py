"""hocil bench on a local Dask distributed cluster of two worker processes."""

from __future__ import annotations

from pathlib import Path

import pytest

from hocil_plan.bench.runner import (
    BenchConfig,
    BenchSettings,
    deterministic_part,
    records_by_key,
    run_benchmark,
)

distributed = pytest.importorskip("distributed")

SIMPLE = Path(__file__).resolve().parent / "data" / "moveit" / "simple"
# Clock-free records: the iteration cap and RRTConnect's solution come well within the limit.
SETTINGS = BenchSettings(time_limit=5.0, iterations=100)


def test_dask_cluster_with_two_workers_runs_a_suite_like_a_sequential_run(tmp_path: Path) -> None:
    def config(out: Path, **kw: object) -> BenchConfig:
        return BenchConfig(
            suites=(str(SIMPLE),),
            planners=("rrtconnect", "bi2rrtstar"),
            runs=3,
            settings=SETTINGS,
            out=out,
            plots=False,
            **kw,  # type: ignore[arg-type]
        )

    sequential = run_benchmark(config(tmp_path / "seq", jobs=0))
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        assert len(cluster.workers) == 2
        on_dask = run_benchmark(config(tmp_path / "dask", scheduler=cluster.scheduler_address))
    seq, dask = records_by_key(sequential.records), records_by_key(on_dask.records)
    assert seq.keys() == dask.keys() and len(seq) == 6
    for key in seq:
        assert deterministic_part(dask[key]) == deterministic_part(seq[key]), key
    assert {r["worker"] for r in on_dask.records}.isdisjoint(
        {r["worker"] for r in sequential.records}
    )
    assert (tmp_path / "dask" / "results.db").is_file()

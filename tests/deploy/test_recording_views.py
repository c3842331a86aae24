"""Every view of the stored blueprint shows data: each view's contents are evaluated through rerun's own
dataframe query on a real recording, and an empty view fails (as "/loop/*_ms" did: rerun 0.41 matches
whole paths and /** subtrees only). Legends carry joint and observation names; the row is a bar chart."""

from __future__ import annotations

import pytest
from deploykit import fast_args

from snaketrack.deploy.deploy_cli import build_and_run
from snaketrack.deploy.recording import views


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    import warnings

    import rerun.chunk as rc

    args = fast_args(tmp_path_factory.mktemp("views"), policy="baseline", duration=3.0)
    summary, code = build_and_run(args)
    assert code == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no footer": the recorder writes none (flat memory); streamed here
        return rc.RrdReader(str(args.recording)).stream().collect()


def _data_columns(store, contents) -> dict[str, int]:
    """Non-null rows per data column of a query over `contents` on the tick timeline."""
    tab = store.reader(index="tick", contents=list(contents)).to_arrow_table()
    return {name: tab.num_rows - tab.column(name).null_count for name in tab.column_names
            if ":" in name and not name.endswith(":names")}  # fmt: skip


@pytest.mark.parametrize("view", views(simulated=True), ids=lambda v: v.name)
def test_every_view_shows_data(store, view):
    filled = {name: n for name, n in _data_columns(store, view.contents).items() if n > 0}
    assert filled, f"view {view.name!r} with contents {view.contents} shows nothing"


def test_the_old_glob_filter_would_have_been_caught(store):
    assert not any(_data_columns(store, ["/loop/*_ms"]).values())


def test_legends_name_the_joints_and_the_observation(store):
    tab = store.reader(index=None, contents=["/joints/commanded", "/policy/obs"]).to_arrow_table()
    names = tab.column("/joints/commanded:SeriesLines:names")[0].as_py()
    assert names == [f"j{i} commanded" for i in range(1, 9)]
    obs = tab.column("/policy/obs:SeriesLines:names")[0].as_py()
    assert len(obs) == 49 and obs[0] == "joint_pos_1" and obs[16] == "head_speed"


def test_paths_stay_one_entity_each(store):
    tab = store.reader(index="tick", contents="/world/**").to_arrow_table()
    entities = {name.split(":")[0] for name in tab.column_names if ":" in name}
    assert entities == {"/world/body", "/world/target", "/world/head_path", "/world/target_path"}

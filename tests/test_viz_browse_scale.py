"""The Browse workspace in real chromium on a store of about 2.4 million grasps (issue #14).

The store is the bundled demo store (8 scenes with views, clouds, trials) plus 20,000 synthetic
scenes of about 120 grasps each (``ddg.data._synthetic``), 2.4M grasp rows in all. The
synthetic scenes are written as index rows only, their array shards absent, as a store looks
whose arrays sit on a disk that is not mounted: browsing (filters, sort, pages, SQL, totals)
reads only the index, so the page must work at full scale, and opening a synthetic grasp must
be one clear message while the rest keeps working. (Writing their trajectories too would add
4 GB and minutes; ``benchmarks/bench_viz_browse.py`` builds that complete store and times the
page on it.)
"""

from __future__ import annotations

import shutil

import pytest
from test_viz_browser import ARGS, CHROMIUM, screenshots_on_failure, text_input, wait_for
from test_viz_browser import pick as browser_pick

from ddg.data import Dataset, browse

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian chromium at /usr/bin/chromium"),
]

SYNTHETIC_SCENES = 20_000
PER_SHARD = 2_000


def write_index_only(root, first: int, n: int) -> None:
    """Synthetic scenes ``first .. first + n − 1`` as one shard of index rows, no arrays."""
    from ddg.data._layout import Layout
    from ddg.data._synthetic import synthetic_batch
    from ddg.data._writer import _write_parquet, batch_tables

    scenes, grasps, _arrays = synthetic_batch(first, n, seed=1)
    shard = f"b-index-only-{first:06d}"
    scene_table, grasp_table = batch_tables(scenes, grasps, shard)
    layout = Layout(root)
    _write_parquet(grasp_table, layout.grasps_file(shard))
    _write_parquet(scene_table, layout.scenes_file(shard))


@pytest.fixture(scope="module")
def big_store(tmp_path_factory):
    from test_viz_session import demo_data_or_skip

    demo = demo_data_or_skip()
    root = tmp_path_factory.mktemp("big") / "store"
    shutil.copytree(demo, root)
    for first in range(1_000, 1_000 + SYNTHETIC_SCENES, PER_SHARD):
        write_index_only(root, first, PER_SHARD)
    return root


@pytest.fixture(scope="module")
def big_app(big_store):
    from test_viz_session import free_port

    from ddg_viz import App

    a = App(big_store, None, "browse", port=free_port())
    yield a
    a.stop()


def pick(page, label: str, option: str) -> None:
    browser_pick(page, label, option, exact=True)


def test_browse_filter_sort_sql_and_open_on_a_2_4m_grasp_store(big_store, big_app):
    sync_api = pytest.importorskip("playwright.sync_api")
    from ddg_viz._defaults import DEMO_DATA

    with Dataset.open(DEMO_DATA) as demo:
        demo_sids = demo.scenes(columns=["scene_id"]).column(0).to_pylist()
    with Dataset.open(big_store) as ds:
        n = ds.count()
        failure = browse(ds, {"outcome": "failure"})
        t = ds.grasps("array_shard LIKE 'b-index-only%'", ["grasp_id"], limit=1)
        synthetic = int(t.column(0)[0].as_py())
    assert n > 2_300_000
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        page = b.new_page(viewport={"width": 1440, "height": 900})
        page.set_default_timeout(120_000)
        before = set(big_app.sessions)
        page.goto(f"http://127.0.0.1:{big_app.server.get_port()}")
        page.get_by_role("tab", name="Browse").click(timeout=60_000)
        wait_for(lambda: set(big_app.sessions) - before, 60, "the page's session")
        s = big_app.sessions[max(set(big_app.sessions) - before)]
        br = s.panels["browse"]
        with screenshots_on_failure("browse-2.4m", page):
            # totals over the whole store are on screen
            page.get_by_text(f"{n:,}").first.wait_for()

            # a filter: the first page's first row and the filtered total, as the library says
            pick(page, "Outcome", "failure")
            gid = int(failure.page.rows[0]["grasp_id"])
            page.locator(f'tr[title="grasp {gid}"]').first.wait_for()
            page.get_by_text(failure.page.summary()).first.wait_for()

            # sort descending by grasp id: the first row is the largest failure id
            pick(page, "Order", "descending")
            wait_for(lambda: br.descending and br.result.page.rows, 60, "descending order")
            with Dataset.open(big_store) as ds:
                top = browse(ds, {"outcome": "failure"}, "grasp_id", True).page.rows[0]
            page.locator(f'tr[title="grasp {int(top["grasp_id"])}"]').first.wait_for()

            # a validated SQL filter narrows to the demo scenes; a row opens and replays
            pick(page, "Outcome", "(any)")
            wait_for(lambda: "outcome" not in br.filters, 60, "the outcome filter cleared")
            pick(page, "Order", "ascending")
            wait_for(lambda: not br.descending, 60, "ascending order")
            sql = "scene_id IN (" + ", ".join(f"'{d}'" for d in demo_sids) + ")"
            sql += " AND outcome = 'success'"
            page.get_by_text("More filters", exact=False).first.click()
            field = text_input(page, "SQL filter")
            field.fill(sql)
            wait_for(lambda: br.gui_sql.value == sql, 60, "the typed SQL at the server")
            page.get_by_role("button", name="Apply SQL").click()
            wait_for(lambda: br.filters.get("sql") == sql and br.row_ids, 60, "the SQL filter")
            label = next(iter(br.row_ids))
            row_gid = br.row_ids[label]
            pick(page, "Row", label)
            replay = s.panels["replay"]
            wait_for(
                lambda: s.selected_grasp_id() == row_gid and replay.playing and replay.frame > 0,
                60,
                f"grasp {row_gid} replaying",
            )
            page.get_by_text(f"grasp {row_gid},").first.wait_for()

            # a bad SQL filter is one message and the table stays as it was
            field.fill("outcome = ")
            wait_for(lambda: br.gui_sql.value == "outcome = ", 60, "the typed SQL at the server")
            page.get_by_role("button", name="Apply SQL").click()
            wait_for(lambda: any(x.error for x in s.notices), 60, "the SQL error")
            assert br.filters.get("sql") == sql

            # a grasp whose arrays are absent: one clear message, the open scene stays
            open_sid = s.bundle.scene_id
            gid_field = text_input(page, "Grasp id")
            gid_field.fill(str(synthetic))
            wait_for(lambda: br.gui_grasp_id.value == str(synthetic), 60, "the typed grasp id")
            errors = sum(x.error for x in s.notices)
            page.get_by_role("button", name="Open grasp").click()
            wait_for(lambda: sum(x.error for x in s.notices) > errors, 60, "the missing arrays")
            note = [x for x in s.notices if x.error][-1]
            assert "b-index-only" in note.body and "array" in note.body, note.body
            assert s.bundle.scene_id == open_sid

            # and the page keeps working: another row still opens
            label2 = list(br.row_ids)[1]
            pick(page, "Row", label2)
            wait_for(lambda: s.selected_grasp_id() == br.row_ids[label2], 60, "the second row")
            page.get_by_text(f"grasp {br.row_ids[label2]},").first.wait_for()
        b.close()

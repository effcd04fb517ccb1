"""The Browse workspace: its queries (``ddg.data._browse``), the panel server-side, and one
filter → table → row → replay flow in headless chromium, on the bundled demo store."""

from __future__ import annotations

import csv
import io
import re
import socket
import time
from pathlib import Path

import pytest

from ddg.data import Dataset, browse, browse_conditions, explain_empty, export_csv
from ddg.errors import ConfigError, DdgError
from ddg.sim import OUTCOMES
from ddg_viz import App
from ddg_viz._defaults import DEMO_DATA
from ddg_viz.panels.browse import PICK_ROW, PICK_SCENE, short_id, table_html

pytestmark = pytest.mark.skipif(
    not (DEMO_DATA / "meta" / "info.json").is_file(), reason=f"no bundled demo store at {DEMO_DATA}"
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ds():
    with Dataset.open(DEMO_DATA) as d:
        yield d


@pytest.fixture(scope="module")
def app():
    a = App(DEMO_DATA, None, "browse", port=free_port())
    yield a
    a.stop()


@pytest.fixture
def s(app):
    session = app.session_for_test()
    yield session
    session.close()


def reference(ds, where: str | None, order: str) -> list[int]:
    """Grasp ids matching ``where`` in ``order``, straight from DuckDB."""
    t = ds.query.sql(
        "grasps",
        lambda src: f"SELECT grasp_id FROM {src} WHERE {where or 'TRUE'} ORDER BY {order}",
    )
    return [int(v) for v in t.column(0).to_pylist()]


def shown_ids(br) -> list[int]:
    return [
        int(g) for g in re.findall(r'<tr style="[^"]*" title="grasp (\d+)"', br.gui_table.content)
    ]


# -- the library ---------------------------------------------------------------------------------


def test_conditions_are_labelled_and_quoted(ds):
    conds = browse_conditions(
        {"class": "mug", "object_id": "x' OR 1=1 --", "disagree": "EM1", "split": "(any)"},
        ds.query.columns("grasps"),
    )
    assert [c.label for c in conds] == [
        "class = mug",
        "object_id contains x' OR 1=1 --",
        "EM1 ≠ label",
    ]
    assert "'x'' OR 1=1 --'" in conds[1].sql  # a literal, not SQL
    assert browse(ds, {"object_id": "x' OR 1=1 --"}).totals.grasps == 0
    with pytest.raises(ConfigError, match="EM4"):
        browse_conditions({"disagree": "EM4"}, ds.query.columns("grasps"))


def test_totals_and_outcomes_by_class_match_duckdb(ds):
    r = browse(ds, {"outcome": "failure"})
    t = ds.query.sql(
        "grasps",
        lambda src: f"SELECT class, count(*) n FROM {src} WHERE outcome = 'failure' GROUP BY 1",
    )
    want = {row["class"]: row["n"] for row in t.to_pylist()}
    assert {c: v["failure"] for c, v in r.totals.by_class.items()} == want
    assert r.totals.grasps == sum(want.values()) == r.page.total and r.totals.success == 0
    assert r.n_scenes == 8 and len(r.scenes) == 8


@pytest.mark.parametrize(
    ("filters", "expect"),
    [
        ({"object_id": "zzz"}, "“object_id contains zzz” alone matches none of the 800 grasps"),
        (
            {"outcome": "success", "cause": "no_contact"},
            "“outcome = success” (200 grasps) and “cause = no_contact” (171) never occur together",
        ),
        ({"sql": "em2 > 0.5"}, "EM2 has no stored scores in this store"),
        ({"disagree": "EM3", "class": "mug"}, "EM3 has no stored scores"),
        (
            {"class": "bowl", "outcome": "collided", "grasp_type_name": "rim_side"},
            "every pair co-occurs, but all 3 together match none",
        ),
    ],
)
def test_an_empty_result_is_explained(ds, filters, expect):
    r = browse(ds, filters)
    assert r.totals.grasps == 0 and r.page.rows == [] and r.page.summary() == "no rows"
    assert any(
        expect.replace("'", "") in w.replace("'", "").replace('"', "") for w in r.explanation
    ), r.explanation


def test_a_matching_filter_needs_no_explanation(ds):
    conds = browse_conditions({"class": "mug"}, ds.query.columns("grasps"))
    assert explain_empty(ds, conds) == []


@pytest.mark.parametrize(
    ("sql", "match"),
    [
        ("gm_rank <", "not a valid filter"),
        ("read_csv('x') IS NULL", "read_csv"),
        ("1=1; DROP TABLE x", "may not contain ';'"),
        ("clss = 'mug'", "clss"),
    ],
)
def test_a_bad_sql_filter_is_one_clear_error(ds, sql, match):
    with pytest.raises(ConfigError, match=re.escape(match)) as info:
        browse(ds, {"sql": sql})
    assert sql in str(info.value)


def test_csv_export_holds_the_filtered_set_in_table_order_and_is_capped(ds):
    where = "(\"class\" = 'mug')"
    exp = export_csv(ds, where, "gm_rank", True)
    rows = list(csv.DictReader(io.StringIO(exp.data.decode())))
    assert exp.rows == exp.total == len(rows) == 100 and not exp.truncated
    assert [int(r["grasp_id"]) for r in rows] == reference(ds, where, "gm_rank DESC, grasp_id DESC")
    assert {r["class"] for r in rows} == {"mug"} and "em1" in rows[0]
    capped = export_csv(ds, None, limit=50)
    assert capped.rows == 50 and capped.total == 800 and capped.truncated
    assert "first 50 of 800" in capped.message() and "capped at 50" in capped.message()
    assert len(list(csv.reader(io.StringIO(capped.data.decode())))) == 51  # header + 50


# -- the panel, server-side ----------------------------------------------------------------------


def test_first_page_totals_paging_and_page_field(s):
    br = s.panels["browse"]
    assert br.counts == {"grasps": 800, "success": 200, "classes": 8, "scenes": 8}
    assert br.gui_summary.content.startswith("rows 1–20 of 800 · page 1 of 40")
    assert len(shown_ids(br)) == 20 and br.gui_page_no.max == 40
    br.gui_pager.value = "next ▶"  # a server-side set fires the click callback
    assert br.gui_summary.content.startswith("rows 21–40 of 800 · page 2 of 40")
    br.gui_page_no.value = 40
    assert br.gui_summary.content.startswith("rows 781–800 of 800 · page 40 of 40")
    ids = shown_ids(br)
    n = len(s.notices)
    br.gui_page_no.value = 41  # past the end: one notification, the page stays
    assert len(s.notices) == n + 1 and s.notices[-1].error and "41" in s.notices[-1].body
    assert shown_ids(br) == ids and br.page == 39


def test_sort_by_column_and_direction(s, ds):
    br = s.panels["browse"]
    br.gui_sort.value = "GM rank"
    br.gui_order.value = "descending"
    want = reference(ds, None, "gm_rank DESC, grasp_id DESC")[:20]
    assert shown_ids(br) == want and br.result.page.rows[0]["gm_rank"] == 99
    br.gui_sort.value = "EM1"
    assert shown_ids(br) == reference(ds, None, "em1 DESC NULLS LAST, grasp_id DESC")[:20]
    assert br.filters["sort"] == "em1" and br.filters["order"] == "descending"
    assert "<th" in br.gui_table.content and ">EM1<" in br.gui_table.content


def test_filters_sql_box_and_a_bad_clause_changes_nothing(s):
    br = s.panels["browse"]
    br.gui_filters["outcome"].value = "success"
    assert br.counts["grasps"] == 200 and br.where() == "(\"outcome\" = 'success')"
    br.gui_sql.value = "gm_rank < 3"
    br.gui_sql_apply.value = "Apply SQL"  # fires the click callback
    assert br.filters == {"outcome": "success", "sql": "gm_rank < 3"}
    good = (dict(br.counts), br.gui_table.content, br.gui_summary.content, list(br.scene_ids))
    n = len(s.notices)
    br.gui_sql.value = "gm_rank <"
    br._on_sql(None)
    assert len(s.notices) == n + 1 and s.notices[-1].error
    assert "'gm_rank <'" in s.notices[-1].body and "not a valid filter" in s.notices[-1].body
    assert (dict(br.counts), br.gui_table.content, br.gui_summary.content, br.scene_ids) == good
    assert br.filters["sql"] == "gm_rank < 3"
    br.gui_sql_apply.value = "Clear all"
    assert br.filters == {} and br.counts["grasps"] == 800 and br.gui_sql.value == ""


def test_a_table_refresh_keeps_sql_being_typed_and_clear_empties_it(s):
    """A sort or filter that lands while SQL is typed but not applied must not wipe it (the
    2.4M-store browser test met this: a slow sort's redraw emptied the field before Apply)."""
    br = s.panels["browse"]
    br.gui_sql.value = "gm_rank < 5"
    br.gui_order.value = "descending"
    br.gui_filters["outcome"].value = "failure"
    assert br.gui_sql.value == "gm_rank < 5" and "sql" not in br.filters
    br.gui_sql_apply.value = "Apply SQL"
    assert br.filters["sql"] == "gm_rank < 5" and br.gui_sql.value == "gm_rank < 5"
    br.set_filters({"outcome": "success"})  # a resumed filter without SQL shows none
    assert br.gui_sql.value == ""
    br.gui_sql.value = "gm_rank < 2"
    br.gui_sql_apply.value = "Clear all"  # clears the filters; the table order stays
    assert br.filters == {"order": "descending"} and br.gui_sql.value == ""


def test_an_empty_filter_says_why_on_the_page(s):
    br = s.panels["browse"]
    br.gui_object.value = "zzz"
    assert br.counts["grasps"] == 0 and "Nothing matches" in br.gui_counts.content
    assert "alone matches none" in br.gui_counts.content
    assert br.gui_rows.options == (PICK_ROW,) and br.gui_rows.disabled
    assert "no rows" in br.gui_table.content and br.scene_ids == []


def test_picking_a_row_opens_its_grasp_and_plays_the_replay(s):
    br = s.panels["browse"]
    br.gui_filters["class"].value = "bowl"
    assert br.gui_rows.options[0] == PICK_ROW and br.gui_rows.value == PICK_ROW
    label = next(o for o in br.gui_rows.options[1:] if not o.endswith("collided"))
    gid = br.row_ids[label]
    br.gui_rows.value = label  # as the page's dropdown would
    replay = s.panels["replay"]
    try:
        assert s.bundle.scene_id == "bowl_017-0" and s.selected_grasp_id() == gid
        assert f"row {gid}" in s.events and replay.playing and replay.recording is not None
        t0 = time.monotonic()
        while replay.frame == 0 and time.monotonic() - t0 < 10:
            time.sleep(0.02)
        assert replay.frame > 0  # the trial is playing
        assert "background:rgba(66,133,244" in br.gui_table.content  # its row is highlighted
        assert br.gui_scenes.value.startswith("bowl_017-0 ")  # the Scene list follows
    finally:
        replay.pause()


def test_jump_to_a_grasp_id(s, ds):
    br = s.panels["browse"]
    gid = reference(ds, "scene_id = 'can_017-0' AND outcome <> 'collided'", "grasp_id")[3]
    br.gui_grasp_id.value = f" {gid} "
    try:
        br.open_grasp_id(br.gui_grasp_id.value)
        assert s.selected_grasp_id() == gid and s.bundle.scene_id == "can_017-0"
    finally:
        s.panels["replay"].pause()
    with pytest.raises(DdgError, match="'12ab' is not a grasp id"):
        br.open_grasp_id("12ab")
    s.guard("Open grasp", br.open_grasp_id, "123")
    assert s.notices[-1].error and "no grasp 123" in s.notices[-1].body


def test_scene_list_placeholder_and_open_scene(s):
    br = s.panels["browse"]
    assert br.gui_scenes.options[0] == PICK_SCENE and len(br.gui_scenes.options) == 9
    br._open_selected()  # nothing picked: the filter's first scene
    assert s.bundle.scene_id == br.scene_ids[0] == "bottle_022-0"
    br.gui_scenes.value = br.gui_scenes.options[2]
    assert s.bundle.scene_id == br.scene_ids[1]


def test_the_first_scene_opens_only_when_the_user_opened_none(app, s, monkeypatch):
    """A new page opens the Browse list's first scene in the background; a scene the user
    opened before that runs stays (the 2.4M-store test met a page whose filter changed first)."""
    monkeypatch.setattr(app, "last_state", None)
    br = s.panels["browse"]
    app._first_scene(s)
    assert s.bundle.scene_id == br.scene_ids[0]
    s.open_scene(br.scene_ids[2])
    app._first_scene(s)
    assert s.bundle.scene_id == br.scene_ids[2]


def test_set_filters_resumes_filter_and_sort(s):
    br = s.panels["browse"]
    br.set_filters({"class": "mug", "sort": "gm_rank", "order": "descending"})
    assert br.gui_filters["class"].value == "mug" and br.gui_sort.value == "GM rank"
    assert br.gui_order.value == "descending" and br.scene_ids == ["mug_021-0"]
    assert br.where() == "(\"class\" = 'mug')" and br.result.page.rows[0]["gm_rank"] == 99
    assert s.state()["filters"] == {"class": "mug", "sort": "gm_rank", "order": "descending"}


def test_export_button_method_returns_the_filtered_csv(s):
    br = s.panels["browse"]
    br.gui_filters["outcome"].value = "collided"
    data = br.download_csv()  # a test session's api has no send_file_download: bytes only
    rows = list(csv.DictReader(io.StringIO(data.decode())))
    assert len(rows) == 111 and {r["outcome"] for r in rows} == {"collided"}
    assert "exported all 111 rows" in br.gui_export_info.content
    assert s.notices[-1].title == "Export CSV" and not s.notices[-1].error


def test_bars_have_a_legend_and_short_ids_keep_the_full_id_in_a_tooltip(s):
    br = s.panels["browse"]
    for o in OUTCOMES:
        assert f"</span> {o}</span>" in br.gui_by_class.content
    long = "ycb_037_scissors_very_long_name-1234567890"
    assert short_id(long) == "…" + long[-12:]
    row = {
        "grasp_id": 437864995810705408,
        "scene_id": long,
        "class": "mug",
        "grasp_type_name": "rim",
        "outcome": "failure",
        "cause": "no_contact",
        "gm_rank": 3,
        "em1": None,
    }
    page = type(br.result.page)([row], 1, 0, 20, "grasp_id", False)
    out = table_html(page, ("em1",), selected=None)
    assert f'title="{long}">{short_id(long)}<' in out and 'title="grasp 437864995810705408"' in out
    assert ">—<" in out  # no EM score stored


# -- in a real browser ---------------------------------------------------------------------------


CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-sync"]


@pytest.mark.browser
@pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian chromium at /usr/bin/chromium")
def test_filter_table_row_replay_in_the_browser(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    a = App(DEMO_DATA, None, "browse", port=free_port())

    def wait(cond, what, timeout=60.0):
        t0 = time.monotonic()
        while not cond():
            assert time.monotonic() - t0 < timeout, f"timed out waiting for {what}"
            time.sleep(0.05)

    try:
        with sync_api.sync_playwright() as p:
            b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
            page = b.new_page(viewport={"width": 1280, "height": 900})
            try:
                page.goto(f"http://127.0.0.1:{a.server.get_port()}")
                page.get_by_role("tab", name="Browse").click(timeout=60_000)
                wait(lambda: a.sessions, "the page's session")
                s = next(iter(a.sessions.values()))
                br = s.panels["browse"]
                page.get_by_label("Outcome", exact=True).click()
                page.get_by_role("option", name="success", exact=True).click()
                page.get_by_text("rows 1–20 of 200 · page 1 of 10").wait_for(timeout=60_000)
                gid = br.result.page.rows[0]["grasp_id"]
                page.locator(f'tr[title="grasp {gid}"]').wait_for(timeout=30_000)
                label = next(k for k, v in br.row_ids.items() if v == gid)
                page.get_by_label("Row", exact=True).click()
                page.get_by_role("option", name=label, exact=True).click()
                replay = s.panels["replay"]
                wait(lambda: s.selected_grasp_id() == gid, "the row's grasp to open")
                wait(lambda: replay.playing and replay.frame > 0, "the replay to play")
                assert s.bundle.scene_id == br.result.page.rows[0]["scene_id"]
            except BaseException:
                page.screenshot(path=str(tmp_path / "browse-failure.png"))
                raise
            finally:
                s_replay = next(iter(a.sessions.values()), None)
                if s_replay is not None:
                    s_replay.panels["replay"].pause()
                b.close()
    finally:
        a.stop()


def test_the_app_can_open_a_chosen_scene_on_every_new_page():
    with pytest.raises(DdgError, match="--scene 'nope-0' is not in .*scenes: .*mug_021-0"):
        App(DEMO_DATA, None, "browse", port=free_port(), scene="nope-0")
    a = App(DEMO_DATA, None, "browse", port=free_port(), scene="pan_000-0")
    try:
        s = a.session_for_test()
        a._first_scene(s)
        assert s.bundle.scene_id == "pan_000-0" != s.panels["browse"].scene_ids[0]
    finally:
        a.stop()

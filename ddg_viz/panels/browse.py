"""Browse: filters over the grasp index, a paged sortable grasp table, outcomes by class, jump
to a grasp or scene, and a CSV export of the filtered set.

Every figure comes from :func:`ddg.data.browse` (DuckDB over the Parquet index; the panel only
draws). Design choices:

* The table is HTML (``gui.add_html``) sized for the ~500 px panel: scene ids show their
  trailing part, every cell carries its full value in a ``title`` tooltip. viser's HTML cannot
  send clicks back, so a **Row** dropdown lists the page's rows under a placeholder first
  option — every real row is a change — and picking one opens the grasp's scene, selects it
  and plays its trial (``Session.open_grasp(..., play=True)``).
* The applied filter is :attr:`filters`; a change runs the queries first and draws only when
  all succeeded, so a bad SQL clause is one notification and nothing else changes. The SQL box
  applies on its button (a text field reports every keystroke).
* Filter changes are "latest wins": a change that arrives while a query runs supersedes the
  queued ones (typing in *Object contains* does not queue one scan per key).
* Dropdowns of scenes and rows start with a placeholder, so choosing the first real entry is
  a change too.
"""

from __future__ import annotations

import html
import threading
import time

from ddg.data import (
    ANY,
    BROWSE_SORTS,
    EXPORT_LIMIT,
    GRASPS_SCHEMA,
    browse,
    browse_conditions,
    conditions_where,
    export_csv,
    stored_em_columns,
)
from ddg.errors import DdgError
from ddg.gm import GRASP_TYPES
from ddg.sim import CAUSES, OUTCOMES
from ddg_viz._colors import OUTCOME_RGB
from ddg_viz._defaults import PAGE_SIZE
from ddg_viz._inputs import read_number
from ddg_viz.panels._base import Panel

OFF = "(off)"
PICK_ROW = "(pick a row to open)"
PICK_SCENE = "(pick a scene to open)"
ORDERS = ("ascending", "descending")
SCENE_LIST = 200
"""Scenes listed in the Scene dropdown (the first, by id; the count line says how many match)."""
DROPDOWNS = (
    ("class", "Class"),
    ("outcome", "Outcome"),
    ("cause", "Failure cause"),
    ("grasp_type_name", "Grasp type"),
    ("split", "Split"),
    ("gm", "GM"),
)
"""Equality filters: the first four shown, the others under *More filters*."""
SQL_HINT = (
    "a WHERE clause over the grasps index, e.g. gm_rank < 5 AND likelihood > 40; columns: "
    "grasp_id, scene_id, object_id, split, class, gm, grasp_type_name, view_id, likelihood, "
    "gm_rank, outcome, cause, pushed, drift_*, em1–em3, emg"
)


def filter_sql(f: dict[str, str]) -> str | None:
    """The Browse filters as one grasps-index filter (see :func:`ddg.data.browse_conditions`)."""
    return conditions_where(browse_conditions(f, GRASPS_SCHEMA.names))


def short_id(text: str, n: int = 13) -> str:
    """The trailing ``n`` characters of an id (``…`` in front when cut)."""
    return text if len(text) <= n else "…" + text[-(n - 1) :]


class BrowsePanel(Panel):
    key, title, tab = "browse", "Browse", "Browse"

    def build(self) -> None:
        app = self.s.app
        self.page = 0
        self.filters: dict[str, str] = {}
        self.sort, self.descending = "grasp_id", False
        self.scene_ids: list[str] = []
        self.counts: dict[str, int] = {"grasps": 0, "success": 0, "classes": 0, "scenes": 0}
        self.result = None
        self.row_ids: dict[str, int] = {}
        self.last_query_s = 0.0
        self.last_export = None
        self._lock = threading.Lock()
        self._gen = 0
        self._shown_text: dict[str, str | None] = {"sql": "", "object_id": ""}
        ds = app.dataset
        self.em_columns = stored_em_columns(ds) if ds is not None else ()
        self.gui_status = self.gui.add_markdown(
            "Filter the store's grasps; pick a **Row** to open its scene and play its trial."
        )
        values = app.filter_values()
        opts = {
            "outcome": list(OUTCOMES),
            "cause": list(CAUSES),
            "grasp_type_name": list(GRASP_TYPES),
        }
        self.gui_filters = {}

        def dropdown(col: str, label: str) -> None:
            choices = (ANY, *(values.get(col) or opts.get(col, [])))
            h = self.gui.add_dropdown(label, choices, initial_value=ANY)
            h.on_update(self._on_filter)
            self.gui_filters[col] = h

        with self.gui.add_folder("Filter"):
            for col, label in DROPDOWNS[:4]:
                dropdown(col, label)
            self.gui_object = self.gui.add_text("Object contains", "", hint="part of an object id")
            self.gui_object.on_update(self._on_filter)
            with self.gui.add_folder("More filters: split, GM, EM, SQL", expand_by_default=False):
                for col, label in DROPDOWNS[4:]:
                    dropdown(col, label)
                ems = tuple(c.upper() for c in self.em_columns)
                self.gui_disagree = self.gui.add_dropdown(
                    "EM ≠ label",
                    (OFF, *ems),
                    initial_value=OFF,
                    disabled=not ems,
                    hint="grasps whose stored EM score (≥ 0.5 = success) contradicts the "
                    "simulated outcome; only EM columns with stored scores are offered",
                )
                self.gui_disagree.on_update(self._on_filter)
                self.gui_sql = self.gui.add_text("SQL filter", "", hint=SQL_HINT)
                self.gui_sql_apply = self.gui.add_button_group("SQL", ("Apply SQL", "Clear all"))
                self.gui_sql_apply.on_click(self._on_sql)
        self.gui_counts = self.gui.add_markdown("")
        with self.gui.add_folder("Table"):
            sorts = [k for k, c in BROWSE_SORTS.items() if not c.startswith("em")]
            sorts += [c.upper() for c in self.em_columns]
            self.gui_sort = self.gui.add_dropdown("Sort by", sorts, initial_value="grasp id")
            self.gui_order = self.gui.add_dropdown("Order", ORDERS, initial_value=ORDERS[0])
            self.gui_sort.on_update(self._on_sort)
            self.gui_order.on_update(self._on_sort)
            self.gui_page_no = self.gui.add_number("Page", 1, min=1, max=1, step=1)
            self.gui_page_no.on_update(self._on_page_no)
            self.gui_pager = self.gui.add_button_group("Prev / next", ("◀ prev", "next ▶"))
            self.gui_pager.on_click(self._on_pager)
            self.gui_summary = self.gui.add_markdown("")
            self.gui_table = self.gui.add_html("")
            self.gui_rows = self.gui.add_dropdown(
                "Row", (PICK_ROW,), hint="open the grasp of a table row and play its trial"
            )
            self.gui_rows.on_update(self._on_row)
        with self.gui.add_folder("Outcomes by class"):
            self.gui_by_class = self.gui.add_html("")
        with self.gui.add_folder("Open by id"):
            self.gui_grasp_id = self.gui.add_text(
                "Grasp id", "", hint="a grasp_id from the index (the table rows' tooltips)"
            )
            self.gui_open_grasp = self.gui.add_button("Open grasp")
            self.gui_open_grasp.on_click(
                lambda _e: self.s.guard("Open grasp", self.open_grasp_id, self.gui_grasp_id.value)
            )
            self.gui_scenes = self.gui.add_dropdown("Scene", (PICK_SCENE,))
            self.gui_scenes.on_update(self._on_scene_pick)
            self.gui_open = self.gui.add_button(
                "Open scene", hint="the scene picked above (the filter's first scene if none)"
            )
            self.gui_open.on_click(lambda _e: self.s.guard("Open scene", self._open_selected))
        with self.gui.add_folder("Export"):
            self.gui_export = self.gui.add_button(
                "Export CSV", hint=f"the filtered grasps in table order, at most {EXPORT_LIMIT:,}"
            )
            self.gui_export.on_click(self._on_export)
            self.gui_export_info = self.gui.add_markdown(
                f"*The filtered set as CSV (the first {EXPORT_LIMIT:,} rows at most).*"
            )
        if ds is None:
            self.gui_status.content = f"**No data.** {app.data_error or ''}"
            return
        self.s.guard("Browse", self.refresh)

    # -- callbacks ---------------------------------------------------------------------------

    def _widget_filters(self) -> dict[str, str]:
        f = {c: h.value for c, h in self.gui_filters.items()}
        f["object_id"] = self.gui_object.value
        f["disagree"] = self.gui_disagree.value
        f["sql"] = self.filters.get("sql", "")
        return f

    def _on_filter(self, _event) -> None:
        if not self._quiet:
            self._request("Filter", self._widget_filters())

    def _on_sql(self, _event) -> None:
        if self.gui_sql_apply.value == "Clear all":
            self._shown_text = dict.fromkeys(self._shown_text)  # the fields empty too
            self._request("Clear", {})
            return
        self._request("SQL filter", {**self._widget_filters(), "sql": self.gui_sql.value})

    def _on_sort(self, _event) -> None:
        if not self._quiet:
            self._request("Sort", self.filters)

    def _on_page_no(self, _event) -> None:
        if self._quiet:
            return
        n = self.result.page.n_pages if self.result is not None else 1
        self.s.guard(
            "Page",
            lambda: self._request(
                "Page", self.filters, read_number(self.gui_page_no, "Page", 1, n, True) - 1
            ),
        )

    def _on_pager(self, _event) -> None:
        n = self.result.page.n_pages if self.result is not None else 1
        step = 1 if "next" in self.gui_pager.value else -1
        page = min(max(0, self.page + step), n - 1)
        if page != self.page:
            self._request("Page", self.filters, page)

    def _on_row(self, _event) -> None:
        if not self._quiet and self.gui_rows.value in self.row_ids:
            self.s.guard("Open grasp", self.open_row, self.gui_rows.value)

    def _on_scene_pick(self, _event) -> None:
        if not self._quiet and self.gui_scenes.value != PICK_SCENE:
            self.s.guard("Open scene", self._open_selected)

    def _on_export(self, event) -> None:
        self.s.guard("Export CSV", self.download_csv, getattr(event, "client", None))

    def _request(self, what: str, filters: dict, page: int = 0) -> None:
        """Apply a filter / sort / page from a widget; the newest request wins."""
        self._gen += 1
        gen = self._gen
        with self._lock:
            if gen != self._gen:
                return  # a newer change arrived while waiting: it runs instead
            sort = BROWSE_SORTS.get(self.gui_sort.value, self.gui_sort.value.lower())
            desc = self.gui_order.value == ORDERS[1]
            self.s.guard(what, self.apply, filters, sort, desc, page)

    # -- public ------------------------------------------------------------------------------

    def where(self) -> str | None:
        """The applied filter as SQL over the grasps index (None: everything)."""
        return filter_sql(self.filters)

    def set_filters(self, d: dict) -> None:
        """Show and apply a filter dict (``filters`` of an earlier page: resume after reload);
        its ``sort`` / ``order`` keys set the table order."""
        d = dict(d or {})
        sort = str(d.pop("sort", self.sort))
        desc = str(d.pop("order", ORDERS[int(self.descending)])) == ORDERS[1]
        self.apply(d, sort, desc, 0)

    def apply(self, filters: dict, sort: str, descending: bool, page: int = 0) -> float:
        """Run the queries for a filter, sort and page; draw only when they all succeeded
        (a DdgError leaves the page as it was). Seconds the queries took."""
        ds = self.s.app.require_dataset()
        t0 = time.perf_counter()
        res = browse(
            ds,
            filters,
            sort,
            descending,
            page,
            PAGE_SIZE,
            scene_limit=SCENE_LIST,
            em_columns=self.em_columns,
        )
        self.last_query_s = time.perf_counter() - t0
        kept = {k: v for k, v in dict(filters).items() if k not in ("sort", "order")}
        self.filters = {k: v for k, v in kept.items() if v not in ("", ANY, OFF, None)}
        if sort != "grasp_id":
            self.filters["sort"] = sort
        if descending:
            self.filters["order"] = ORDERS[1]
        self.sort, self.descending, self.page = sort, bool(descending), res.page.page
        self.result = res
        self._show(res)
        self.s.events.append(f"browse {res.page.summary()}")
        return self.last_query_s

    def refresh(self) -> float:
        """Run :attr:`filters` at :attr:`page` again (after a programmatic change)."""
        return self.apply(dict(self.filters), self.sort, self.descending, self.page)

    def open_row(self, label: str) -> int:
        """Open the grasp of a Row option (its scene, selected, replay playing)."""
        if label not in self.row_ids:
            raise DdgError(f"Row: {label!r} is not a row of this page")
        gid = self.row_ids[label]
        self.s.events.append(f"row {gid}")
        return self.s.open_grasp(gid, play=True)

    def open_grasp_id(self, text: str) -> int:
        """Open the grasp whose id is typed (its scene, selected, replay playing)."""
        t = str(text).strip()
        if not t.isdigit():
            raise DdgError(
                f"Grasp id: {text!r} is not a grasp id (expected a whole number >= 0, such as "
                f"the grasp_id in a table row's tooltip)"
            )
        return self.s.open_grasp(int(t), play=True)

    def export_csv(self) -> bytes:
        """The filtered set in table order as CSV bytes (at most ``EXPORT_LIMIT`` rows);
        :attr:`last_export` keeps the row counts and the message."""
        ds = self.s.app.require_dataset()
        exp = export_csv(
            ds, self.where(), self.sort, self.descending, EXPORT_LIMIT, self.em_columns
        )
        self.last_export = exp
        self.gui_export_info.content = f"*{exp.message()} · {len(exp.data) / 1e6:.1f} MB*"
        return exp.data

    def download_csv(self, client=None) -> bytes:
        """:meth:`export_csv`, sent to the browser as a download when the page can take one."""
        data = self.export_csv()
        send = getattr(client, "send_file_download", None) or getattr(
            self.s.api, "send_file_download", None
        )
        if send is not None:
            send("ddg-grasps.csv", data, save_immediately=True)
        self.s.notify("Export CSV", self.last_export.message())
        return data

    # -- session hooks -----------------------------------------------------------------------

    def on_scene(self) -> None:
        """Show the opened scene in the Scene dropdown when it is listed (else the
        placeholder), so the dropdown never names another scene than the one on screen."""
        sid = self.s.bundle.scene_id if self.s.bundle is not None else None
        match = next((o for o in self.gui_scenes.options if o.split(" ")[0] == sid), PICK_SCENE)
        if self.gui_scenes.value != match:
            with self.quiet():
                self.gui_scenes.value = match

    def on_select(self) -> None:
        """Highlight the selected grasp's row (and name it in the Row dropdown) when it is on
        this page."""
        if self.result is None:
            return
        gid = self.s.selected_grasp_id()
        label = next((k for k, v in self.row_ids.items() if v == gid), PICK_ROW)
        with self.quiet():
            self.gui_rows.value = label
        self.gui_table.content = self._table_html(self.result)

    # -- drawing -----------------------------------------------------------------------------

    def _open_selected(self) -> None:
        v = self.gui_scenes.value
        sid = v.split(" ")[0] if v != PICK_SCENE else (self.scene_ids or [None])[0]
        if sid is None:
            raise DdgError("no scene matches the filter")
        self.s.open_scene(sid)

    def _show(self, res) -> None:
        tot, pg = res.totals, res.page
        self.counts = {
            "grasps": tot.grasps,
            "success": tot.success,
            "classes": tot.classes,
            "scenes": res.n_scenes,
        }
        self.scene_ids = [r["scene_id"] for r in res.scenes]
        rate = tot.success / tot.grasps if tot.grasps else 0.0
        line = (
            f"**{tot.grasps:,}** grasps in {res.n_scenes:,} scenes · {rate:.1%} success · "
            f"{tot.classes} classes"
        )
        if res.conditions:
            line += "  \nfilter: " + " · ".join(f"`{c.label}`" for c in res.conditions)
        if res.explanation:
            line += "  \n**Nothing matches:** " + "; ".join(res.explanation) + "."
        scene_opts = [
            f"{r['scene_id']} · {r['class']} · {r['n']} grasps · {r['success']:.0%}"
            for r in res.scenes
        ]
        self.row_ids = {}
        for k, r in enumerate(pg.rows):
            label = (
                f"{pg.first + k:,}. {short_id(r['scene_id'])} · {r['grasp_type_name']} · "
                f"{r['outcome'] or 'unsimulated'}"
            )
            self.row_ids[label] = int(r["grasp_id"])
        gid = self.s.selected_grasp_id()
        row_value = next((k for k, v in self.row_ids.items() if v == gid), PICK_ROW)
        sid = self.s.bundle.scene_id if self.s.bundle is not None else None
        scene_value = next((o for o in scene_opts if o.split(" ")[0] == sid), PICK_SCENE)
        with self.s.api.atomic(), self.quiet():
            self.gui_counts.content = line
            summary = pg.summary()
            if res.n_scenes > len(res.scenes):
                summary += f" · Scene list: first {len(res.scenes)} of {res.n_scenes:,} scenes"
            self.gui_summary.content = summary
            self.gui_table.content = self._table_html(res)
            self.gui_by_class.content = _bars(tot.by_class)
            self.gui_rows.options = (PICK_ROW, *self.row_ids)
            self.gui_rows.value = row_value
            self.gui_rows.disabled = not self.row_ids
            self.gui_scenes.options = (PICK_SCENE, *scene_opts)
            self.gui_scenes.value = scene_value
            self.gui_page_no.max = pg.n_pages
            self.gui_page_no.value = pg.page + 1
            self.gui_sort.value = next(
                (k for k, c in BROWSE_SORTS.items() if c == self.sort), self.gui_sort.value
            )
            self.gui_order.value = ORDERS[int(self.descending)]
            for col, h in self.gui_filters.items():
                v = self.filters.get(col, ANY)
                if v not in h.options:
                    h.options = (*h.options, v)
                h.value = v
            self._show_text(self.gui_object, "object_id")
            em = self.filters.get("disagree", OFF)
            if em not in self.gui_disagree.options:
                self.gui_disagree.options = (*self.gui_disagree.options, em)
            self.gui_disagree.value = em
            self._show_text(self.gui_sql, "sql")

    def _show_text(self, handle, key: str) -> None:
        """Show an applied text filter in its field only when it changed: a table refresh
        (another filter, sort or page) must not wipe what the user is typing there."""
        applied = self.filters.get(key, "")
        if applied != self._shown_text[key]:
            self._shown_text[key] = applied
            handle.value = applied

    def _table_html(self, res) -> str:
        return table_html(res.page, self.em_columns, self.s.selected_grasp_id())


def _cell(text, title=None, style: str = "") -> str:
    t = html.escape(str(text))
    tip = f' title="{html.escape(str(title))}"' if title is not None else f' title="{t}"'
    return f'<td style="{_TD}{style}"{tip}>{t}</td>'


_TD = "padding:1px 3px;overflow:hidden;text-overflow:ellipsis;white-space:nowrap;"
_COLS = (
    ("#", "8%"),
    ("scene", "20%"),
    ("class", "12%"),
    ("type", "16%"),
    ("outcome", "13%"),
    ("cause", "17%"),
    ("GM", "6%"),
)


def table_html(page, em_columns=(), selected: int | None = None) -> str:
    """One table page as a compact HTML table that fits the ~500 px panel; full values in
    ``title`` tooltips; the selected grasp's row highlighted."""
    cols = [*_COLS, *((c.upper(), "8%") for c in em_columns)]
    head = "".join(
        f'<th style="{_TD}text-align:left;width:{w};border-bottom:1px solid #999">{n}</th>'
        for n, w in cols
    )
    body = []
    for k, r in enumerate(page.rows):
        gid = int(r["grasp_id"])
        rgb = OUTCOME_RGB.get(r["outcome"], OUTCOME_RGB[None])
        dot = f'<span style="color:rgb{rgb}">●</span> '
        out = html.escape(r["outcome"] or "unsimulated")
        cells = [
            _cell(f"{page.first + k:,}", f"grasp {gid}"),
            _cell(short_id(r["scene_id"]), r["scene_id"]),
            _cell(r["class"]),
            _cell(r["grasp_type_name"]),
            f'<td style="{_TD}" title="{out}">{dot}{out}</td>',
            _cell((r["cause"] or "—").replace("_", " "), r["cause"] or "no cause"),
            _cell(r["gm_rank"], "GM rank (0 = the GM's most likely)", "text-align:right;"),
        ]
        for c in em_columns:
            v = r.get(c)
            cells.append(_cell("—" if v is None else f"{v:.2f}", c, "text-align:right;"))
        bg = "background:rgba(66,133,244,0.25);font-weight:600;" if gid == selected else ""
        stripe = "" if bg or k % 2 == 0 else "background:rgba(127,127,127,0.08);"
        body.append(f'<tr style="{bg}{stripe}" title="grasp {gid}">{"".join(cells)}</tr>')
    if not body:
        span = len(cols)
        body.append(f'<tr><td colspan="{span}" style="{_TD}font-style:italic">no rows</td></tr>')
    return (
        '<table style="width:100%;table-layout:fixed;border-collapse:collapse;font-size:11px;'
        f'line-height:15px"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'
    )


def _bars(per: dict[str, dict[str, int]]) -> str:
    """Stacked horizontal bars of outcomes per class with a legend, as small inline HTML."""
    legend = " ".join(
        f'<span style="white-space:nowrap"><span style="display:inline-block;width:9px;'
        f'height:9px;background:rgb{OUTCOME_RGB[o]}"></span> {o}</span>'
        for o in OUTCOMES
    )
    out = [
        '<div style="font-size:11px;line-height:13px">',
        f'<div style="margin-bottom:3px">{legend} · right: success rate (grasps)</div>',
    ]
    if not per:
        out.append("<i>no grasps</i>")
    for cls in sorted(per):
        counts = per[cls]
        total = sum(counts.values()) or 1
        segs = "".join(
            f'<span style="display:inline-block;height:9px;'
            f"width:{100 * counts.get(o, 0) / total:.1f}%;"
            f'background:rgb{OUTCOME_RGB[o]}" title="{o}: {counts.get(o, 0):,}"></span>'
            for o in OUTCOMES
        )
        rate = counts.get("success", 0) / total
        out.append(
            f'<div style="display:flex;gap:4px"><span style="width:72px;overflow:hidden">'
            f"{html.escape(cls)}</span>"
            f'<span style="flex:1;white-space:nowrap;display:flex">{segs}</span>'
            f'<span style="width:92px;text-align:right">{rate:.0%} ({total:,})</span></div>'
        )
    out.append("</div>")
    return "".join(out)

"""Browse: filters over the grasp index, counts, outcomes by class, paged scenes and grasps."""

from __future__ import annotations

import time

from ddg.data import sql_literal
from ddg.gm import GRASP_TYPES
from ddg.sim import CAUSES, OUTCOMES
from ddg_viz._colors import OUTCOME_RGB
from ddg_viz._defaults import PAGE_SIZE
from ddg_viz.panels._base import Panel

ANY = "(any)"
DISAGREE = ("(off)", "EM1", "EM2", "EM3")


def filter_sql(f: dict[str, str]) -> str | None:
    """The Browse filters as a grasps-index filter (validated again by ``ddg.data``)."""
    parts = []
    for col in ("split", "class", "gm", "outcome", "cause", "grasp_type_name"):
        v = f.get(col, ANY)
        if v and v != ANY:
            parts.append(f"{col} = {sql_literal(v)}")
    obj = f.get("object_id", "").strip()
    if obj:
        parts.append(f"contains(object_id, {sql_literal(obj)})")
    em = f.get("disagree", DISAGREE[0])
    if em in DISAGREE[1:]:
        c = em.lower()
        parts.append(f"{c} IS NOT NULL AND (({c} >= 0.5) <> (outcome = 'success'))")
    return " AND ".join(parts) or None


class BrowsePanel(Panel):
    key, title, tab = "browse", "Browse", "Browse"

    def build(self) -> None:
        app = self.s.app
        self.page = 0
        self.filters: dict[str, str] = {}
        self.last_query_s = 0.0
        self.gui_status = self.gui.add_markdown("")
        values = app.filter_values()
        self.gui_filters = {}
        for col, label, opts in (
            ("split", "Split", values.get("split", [])),
            ("class", "Class", values.get("class", [])),
            ("gm", "GM", values.get("gm", [])),
            ("outcome", "Outcome", list(OUTCOMES)),
            ("cause", "Failure cause", list(CAUSES)),
            ("grasp_type_name", "Grasp type", list(GRASP_TYPES)),
        ):
            h = self.gui.add_dropdown(label, (ANY, *opts), initial_value=ANY)
            self.gui_filters[col] = h
            h.on_update(self._on_filter)
        self.gui_object = self.gui.add_text("Object contains", "")
        self.gui_object.on_update(self._on_filter)
        self.gui_disagree = self.gui.add_dropdown("EM ≠ label", DISAGREE, initial_value=DISAGREE[0])
        self.gui_disagree.on_update(self._on_filter)
        self.gui_counts = self.gui.add_markdown("")
        self.gui_by_class = self.gui.add_html("")
        self.gui_page = self.gui.add_button_group("Page", ("◀ prev", "next ▶"))
        self.gui_page.on_click(self._on_page)
        self.gui_scenes = self.gui.add_dropdown("Scene", ("(none)",))
        self.gui_open = self.gui.add_button("Open scene")
        self.gui_open.on_click(lambda _: self.s.guard("Open scene", self._open_selected))
        self.gui_scenes.on_update(self._on_scene_pick)
        self.gui_grasps = self.gui.add_dropdown("Grasp", ("(none)",))
        self.gui_grasps.on_update(self._on_grasp_pick)
        if app.dataset is None:
            self.gui_status.content = f"**No data.** {app.data_error or ''}"
            return
        self.s.guard("Browse", self.refresh)

    # -- callbacks ---------------------------------------------------------------------------

    def _on_filter(self, _event) -> None:
        if self._quiet:
            return
        self.filters = {c: h.value for c, h in self.gui_filters.items()}
        self.filters["object_id"] = self.gui_object.value
        self.filters["disagree"] = self.gui_disagree.value
        self.page = 0
        self.s.guard("Filter", self.refresh)

    def _on_page(self, event) -> None:
        self.page = max(0, self.page + (1 if "next" in self.gui_page.value else -1))
        self.s.guard("Page", self.refresh)

    def _on_scene_pick(self, event) -> None:
        if not self._quiet and event.client is not None:
            self.s.guard("Open scene", self._open_selected)

    def _on_grasp_pick(self, event) -> None:
        if not self._quiet and event.client is not None:
            self.s.guard("Open grasp", self.open_grasp, self.gui_grasps.value)

    def _open_selected(self) -> None:
        sid = self.gui_scenes.value.split(" ")[0]
        if sid and sid != "(none)":
            self.s.open_scene(sid)

    def open_grasp(self, label: str) -> None:
        gid = int(label.split(" ")[0]) if label and label[0].isdigit() else None
        if gid is None:
            return
        sid = self.grasp_scene.get(gid)
        if self.s.bundle is None or self.s.bundle.scene_id != sid:
            self.s.open_scene(sid)
        idx = [int(i) for i in self.s.candidates.grasp_id].index(gid)
        self.s.select_candidate(idx)

    def on_scene(self) -> None:
        """Show the opened scene in the Scene dropdown when it is on this page (a scene opened
        from a grasp row, a layout or the API would otherwise leave another one named there)."""
        sid = self.s.bundle.scene_id if self.s.bundle is not None else None
        match = next((o for o in self.gui_scenes.options if o.split(" ")[0] == sid), None)
        if match is not None and self.gui_scenes.value != match:
            with self.quiet():
                self.gui_scenes.value = match

    # -- queries -----------------------------------------------------------------------------

    def where(self) -> str | None:
        return filter_sql(self.filters)

    def refresh(self) -> float:
        """Run the filter: counts, outcomes by class, one page of scenes and grasps; seconds."""
        ds = self.s.app.require_dataset()
        t0 = time.perf_counter()
        from ddg.data import where_sql

        cond = where_sql(self.where(), ds.query.columns("grasps"))
        by_class = ds.query.sql(
            "grasps",
            lambda src: (
                f"SELECT class, outcome, count(*) AS n, count(DISTINCT scene_id) AS s "
                f"FROM {src} WHERE {cond} GROUP BY ALL"
            ),
        )
        off = self.page * PAGE_SIZE
        scenes = ds.query.sql(
            "grasps",
            lambda src: (
                f"SELECT scene_id, count(*) AS n, "
                f"avg(CASE WHEN outcome = 'success' THEN 1.0 ELSE 0.0 END) AS p FROM {src} "
                f"WHERE {cond} GROUP BY scene_id ORDER BY scene_id LIMIT {PAGE_SIZE} OFFSET {off}"
            ),
        )
        grasps = ds.grasps(
            self.where(),
            ["grasp_id", "scene_id", "grasp_type_name", "outcome"],
            limit=PAGE_SIZE,
            offset=off,
            order_by="grasp_id",
        )
        self.last_query_s = time.perf_counter() - t0
        self._show(by_class, scenes, grasps)
        return self.last_query_s

    def _show(self, by_class, scenes, grasps) -> None:
        rows = by_class.to_pylist() if by_class is not None else []
        n = sum(r["n"] for r in rows)
        succ = sum(r["n"] for r in rows if r["outcome"] == "success")
        per: dict[str, dict[str, int]] = {}
        for r in rows:
            per.setdefault(r["class"], {})[r["outcome"]] = r["n"]
        self.counts = {"grasps": n, "success": succ, "classes": len(per)}
        self.gui_counts.content = (
            f"**{n:,}** grasps · {succ / n if n else 0:.1%} success · {len(per)} classes · "
            f"page {self.page + 1}"
        )
        self.gui_by_class.content = _bars(per)
        srows = scenes.to_pylist() if scenes is not None else []
        labels = [f"{r['scene_id']} · {r['n']} · {r['p']:.0%}" for r in srows] or ["(none)"]
        glist = grasps.to_pylist()
        self.grasp_scene = {r["grasp_id"]: r["scene_id"] for r in glist}
        glabels = [f"{r['grasp_id']} · {r['grasp_type_name']} · {r['outcome']}" for r in glist] or [
            "(none)"
        ]
        with self.quiet():
            self.gui_scenes.options = labels
            self.gui_scenes.value = labels[0]
            self.gui_grasps.options = glabels
            self.gui_grasps.value = glabels[0]
        self.scene_ids = [r["scene_id"] for r in srows]


def _bars(per: dict[str, dict[str, int]]) -> str:
    """Stacked horizontal bars of outcomes per class, as small inline HTML."""
    out = ['<div style="font-size:11px;line-height:13px">']
    for cls in sorted(per):
        counts = per[cls]
        total = sum(counts.values()) or 1
        segs = "".join(
            f'<span style="display:inline-block;height:9px;'
            f"width:{100 * counts.get(o, 0) / total:.1f}%;"
            f'background:rgb{OUTCOME_RGB[o]}"></span>'
            for o in OUTCOMES
        )
        rate = counts.get("success", 0) / total
        out.append(
            f'<div style="display:flex;gap:4px"><span style="width:72px">{cls}</span>'
            f'<span style="flex:1;white-space:nowrap">{segs}</span><span>{rate:.0%}</span></div>'
        )
    out.append("</div>")
    return "".join(out)

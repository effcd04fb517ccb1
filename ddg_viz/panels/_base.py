"""The panel base: one section of a workspace tab in one client's GUI, plus the hooks the
session calls (a scene opened, the candidates re-ranked, a candidate selected, the page left)."""

from __future__ import annotations

import contextlib


class Panel:
    """A small class owning its GUI handles (``gui_*``) and scene nodes for one session.

    ``tab`` names the workspace tab the panel draws into (``ddg_viz._session.WORKSPACES``);
    ``section``, when set, puts the panel in a folder of that title inside the tab (two panels
    may share a tab). Widgets added in :meth:`build` land there.
    """

    key = ""
    title = ""
    tab = ""
    section = ""

    def __init__(self, session) -> None:
        self.s = session
        self.gui = session.api.gui
        self.scene = session.api.scene
        self._quiet = False
        with session.tab(self.tab or self.title):
            if self.section:
                self.gui_folder = self.gui.add_folder(
                    self.section, expand_by_default=self.key in session.layout.open
                )
                with self.gui_folder:
                    self.build()
            else:
                self.gui_folder = None
                self.build()

    def build(self) -> None:
        raise NotImplementedError

    @contextlib.contextmanager
    def quiet(self):
        """Programmatic value changes inside this block do not re-enter the callbacks."""
        old, self._quiet = self._quiet, True
        try:
            yield
        finally:
            self._quiet = old

    def layer(self, name: str) -> bool:
        return bool(self.s.layout.layers.get(name, True))

    def on_scene(self) -> None:
        """A scene was opened."""

    def on_view(self) -> None:
        """Another view of the open scene was chosen."""

    def on_rank(self) -> None:
        """The candidates were (re-)ranked."""

    def on_select(self) -> None:
        """A candidate was selected."""

    def close(self) -> None:
        """The client left (or the page's layout changed); stop background work."""

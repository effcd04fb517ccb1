"""The panel base: a folder in one client's GUI plus hooks the session calls."""

from __future__ import annotations

import contextlib


class Panel:
    """A small class owning its GUI handles (``gui_*``) and scene nodes for one session."""

    key = ""
    title = ""

    def __init__(self, session) -> None:
        self.s = session
        self.gui = session.api.gui
        self.scene = session.api.scene
        self._quiet = False
        self.gui_folder = self.gui.add_folder(
            self.title, expand_by_default=self.key in session.layout.open
        )
        with self.gui_folder:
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

    def on_rank(self) -> None:
        """The candidates were (re-)ranked."""

    def on_select(self) -> None:
        """A candidate was selected."""

    def close(self) -> None:
        """The client left; stop background work."""

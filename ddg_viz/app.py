"""``ddg-viz``: the viser app over a ddg store (start-up, shared read-only state, sessions).

Shared here: the open store, the scene cache, the scorers, GM1 and Compare's set scores — data,
never a selection. Each browser client gets its own :class:`~ddg_viz._session.Session`.
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import threading
import time
from pathlib import Path

from ddg.em import find_checkpoints
from ddg.errors import ConfigError, DatasetError, DdgError
from ddg.eval import SetScoreCache
from ddg_viz import _defaults as D
from ddg_viz._layout import Layout, available, load_layout
from ddg_viz._scene_data import BundleCache
from ddg_viz._scorers import (
    GM_LIKELIHOOD,
    Scorer,
    ensemble,
    gm_likelihood,
    load_checkpoint_scorer,
    stored_em,
)
from ddg_viz._session import ServerApi, Session

log = logging.getLogger("ddg_viz")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class App:
    """The store, scorers and per-client sessions of one ``ddg-viz`` server."""

    def __init__(
        self,
        data: str | Path | None = D.DEMO_DATA,
        em: str | Path | None = D.EM_CHECKPOINTS,
        layout: str | Layout | None = D.DEFAULT_LAYOUT,
        host: str = D.HOST,
        port: int = D.PORT,
        scorers: list[Scorer] | None = None,
        serve: bool = True,
        record_dir: str | Path | None = None,
        scene: str | None = None,
        hand_specs: list[str | Path] | None = None,
    ) -> None:
        self.errors: list[tuple[str, str]] = []
        self.record_dir = Path(record_dir) if record_dir else Path.cwd() / D.RECORD_DIR
        """Where the Record workspace writes .rrd files (a browser names only the file)."""
        self.layout = self._layout(layout)
        self.dataset, self.data_error = self._open(data)
        self.hand_name = (
            self.dataset.info.get("hand", {}).get("name", D.HAND) if self.dataset else D.HAND
        )
        self.teach_hands = self._teach_hands(hand_specs or [])
        """Hands the Teach workspace offers: the store's, the other built-in ones, then each
        ``hand_specs`` path (a spec.toml or its folder), checked when the app starts."""
        self.bundles = BundleCache()
        self.set_scores = SetScoreCache()
        """Compare's filtered-set samples and scores, shared by every page (a reloaded one too)."""
        self._scorers: dict[str, Scorer] = {GM_LIKELIHOOD: gm_likelihood()}
        self._add_stored_em()
        checkpoints = find_checkpoints(Path(em) if em else None)
        for path in checkpoints:
            try:
                sc = load_checkpoint_scorer(path, self.hand_name)
                self._scorers[sc.name] = sc
            except DdgError as exc:
                self._error("EM checkpoint", f"{path.name} not loaded: {exc}")
            except Exception as exc:  # noqa: BLE001 - a broken checkpoint must not stop the app
                self._error("EM checkpoint", f"{path.name} not loaded: {type(exc).__name__}: {exc}")
        if em and not checkpoints:
            log.info("no EM checkpoint at %s: ranking by GM likelihood only", em)
        loaded = [sc for sc in self._scorers.values() if sc.tunable]
        if len(loaded) > 1:  # the best ranker of the paper's evaluation: EM-G & EM1 lite
            sc = ensemble(loaded)
            self._scorers[sc.name] = sc
        from ddg.em._shipped import DEFAULT_STEM

        self.default_scorer = DEFAULT_STEM if DEFAULT_STEM in self._scorers else GM_LIKELIHOOD
        """The ranker a page starts with when its layout names none: the shipped EM-G."""
        for sc in scorers or []:
            self._scorers[sc.name] = sc
        self._gms: dict = {}
        self._gm_lock = threading.Lock()
        self.sessions: dict[int, Session] = {}
        self.last_state: dict | None = None
        """What the last closed page showed (``Session.state``): a reload resumes there."""
        self.scene = self._check_scene(scene)
        """The scene a new page opens (None: the first of the Browse list); a reload still
        resumes where the last page was."""
        self.server = None
        if serve:
            self._serve(host, port)

    # -- start-up ----------------------------------------------------------------------------

    def _check_scene(self, scene: str | None) -> str | None:
        if scene is None or self.dataset is None:
            return scene
        if not self.dataset.has_scene(scene):
            ids = self.dataset.scenes(columns=["scene_id"]).column("scene_id").to_pylist()
            more = f" (and {len(ids) - 20} more)" if len(ids) > 20 else ""
            self.dataset.close()
            raise DatasetError(f"--scene {scene!r} is not in {self.dataset.root}; scenes: "
                               f"{', '.join(ids[:20])}{more}")  # fmt: skip
        return scene

    def _error(self, title: str, body: str) -> None:
        self.errors.append((title, body))
        log.error("%s: %s", title, body)

    def _layout(self, layout) -> Layout:
        if isinstance(layout, Layout):
            return layout
        try:
            return load_layout(layout)
        except ConfigError as exc:
            self._error("Layout", str(exc))
            return Layout()

    def _open(self, data):
        from ddg.data import Dataset

        if data is None:
            return None, "no data directory given (--data DIR)"
        try:
            ds = Dataset.open(data)
            ds.count_scenes()  # reads the index now, so a broken store fails here
            return ds, None
        except DdgError as exc:
            msg = f"cannot open the store at {data}: {exc}"
        except Exception as exc:  # noqa: BLE001 - any broken store must still leave a running app
            msg = f"cannot open the store at {data}: {type(exc).__name__}: {exc}"
        self._error("Data", msg)
        return None, msg

    def _add_stored_em(self) -> None:
        if self.dataset is None:
            return
        t = self.dataset.query.sql(
            "grasps", lambda src: f"SELECT count(em1) a, count(em2) b, count(em3) c FROM {src}"
        )
        if t is None:
            return
        for col, n in zip(("EM1", "EM2", "EM3"), t.to_pylist()[0].values(), strict=True):
            if n:
                sc = stored_em(col)
                self._scorers[sc.name] = sc

    def _serve(self, host: str, port: int) -> None:
        import viser

        from ._viser_events import install

        install()  # viser's buffers are woken from callback threads: see _viser_events

        if not is_loopback(host):
            log.warning("binding %s: the viewer is reachable from other machines", host)
            print(f"WARNING: ddg-viz binds {host}, not loopback; anyone on the network can open it")
        self.server = viser.ViserServer(host=host, port=port, label="ddg-viz")
        self.server.scene.set_up_direction("+z")
        self.server.initial_camera.position = self.layout.camera_position
        self.server.initial_camera.look_at = self.layout.camera_look_at
        self.server.gui.configure_theme(control_width="large", show_share_button=False)
        self.server.gui.main_panel.set_width(D.PANEL_WIDTH)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    def _connect(self, client) -> None:
        session = Session(self, client, self.layout, client.client_id)
        self.sessions[client.client_id] = session
        for title, body in self.errors:
            session.notify(title, body, error=True)
        if self.dataset is None and not self.errors:
            session.notify("Data", self.data_error or "no data", error=True)
        if self.dataset is not None:  # in the background: other pages connect meanwhile
            threading.Thread(
                target=session.guard, args=("Open", self._first_scene, session), daemon=True
            ).start()

    def _first_scene(self, session: Session) -> None:
        """A new page opens a scene at once: the one the last closed page showed (a reload
        resumes there, grasp included), else the app's ``scene``, else the first scene of the
        Browse list as the page showed it on connecting. Nothing opens if the user opened a
        scene meanwhile."""
        browse = session.panels.get("browse")
        ids = list(browse.scene_ids) if browse is not None else []
        cam = getattr(session.api, "camera", None)
        t0 = time.monotonic()  # the canvas size frames the object: wait for the page's report
        while cam is not None and cam.update_timestamp == 0.0 and time.monotonic() - t0 < 10.0:
            time.sleep(0.05)
        if session.bundle is not None:
            return
        last = self.last_state
        if last and last.get("scene_id"):
            try:
                session.resume(last)
                return
            except DdgError as exc:  # the store changed under it: start fresh
                log.info("not resuming %s: %s", last, exc)
        if self.scene is not None:
            session.open_scene(self.scene)
        elif ids:
            session.open_scene(ids[0])

    def _disconnect(self, client) -> None:
        s = self.sessions.pop(client.client_id, None)
        if s is not None:
            if s.bundle is not None:
                self.last_state = s.state()
            s.close()

    def layout_names(self) -> list[str]:
        """The layouts a page can switch to (``layouts/*.toml``), this server's own first."""
        return list(dict.fromkeys([self.layout.name, *available()]))

    # -- what sessions use -------------------------------------------------------------------

    def require_dataset(self):
        if self.dataset is None:
            raise DdgError(self.data_error or "no data loaded")
        return self.dataset

    def scorer_names(self) -> list[str]:
        return list(self._scorers)

    def scorer(self, name: str) -> Scorer:
        if name not in self._scorers:
            raise DdgError(f"unknown ranker {name!r}; known: {', '.join(self._scorers)}")
        return self._scorers[name]

    def is_em(self, name: str) -> bool:
        return name in self._scorers and self._scorers[name].is_em

    def filter_values(self) -> dict[str, list[str]]:
        """Distinct split / class / GM values of the scenes index, for the Browse dropdowns."""
        if self.dataset is None:
            return {}
        out = {}
        for col in ("split", "class", "gm"):
            t = self.dataset.query.sql(
                "scenes", lambda src, c=col: f'SELECT DISTINCT "{c}" v FROM {src} ORDER BY v'
            )
            out[col] = [v for v in (t.column("v").to_pylist() if t is not None else []) if v]
        return out

    def gm1(self):
        """GM1 learned from the shipped demonstrations (once per process)."""
        return self.gm("gm1")

    def gm(self, name: str = "gm1"):
        """The shipped generative model ``name`` ("gm1" or "gm2"), learned or loaded once per
        process (GM2's first learning takes about half a minute, then it is cached on disk)."""
        with self._gm_lock:
            if name not in self._gms:
                from ddg.gm._pretrained import default_gm

                self._gms[name] = default_gm(name, self.hand_name)
            return self._gms[name]

    def session_for_test(self) -> Session:
        """A session drawing into the whole server (no browser): server-side tests, benchmarks."""
        api = ServerApi(self.server)
        s = Session(self, api, self.layout, client_id=-1 - len(self.sessions))
        self.sessions[s.client_id] = s
        return s

    def _teach_hands(self, specs: list) -> list[str]:
        from ddg.hands import builtin_hands, load_hand

        keys = [self.hand_name] + [n for n in builtin_hands() if n != self.hand_name]
        for spec in specs:
            load_hand(spec)  # a bad spec is one HandError naming the file, before serving
            keys.append(str(Path(spec).resolve()))
        return list(dict.fromkeys(keys))

    def stop(self) -> None:
        for s in list(self.sessions.values()):
            s.close()
        if self.server is not None:
            self.server.stop()
        if self.dataset is not None:
            self.dataset.close()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="ddg-viz", description="Browse and inspect a ddg store.")
    p.add_argument("--data", default=str(D.DEMO_DATA), help="store directory (default: demo)")
    p.add_argument("--em", default=str(D.EM_CHECKPOINTS), help="EM checkpoint file or directory")
    p.add_argument("--layout", default=D.DEFAULT_LAYOUT, help=f"one of {', '.join(available())}")
    p.add_argument("--host", default=D.HOST, help="bind address (default loopback)")
    p.add_argument("--port", type=int, default=D.PORT)
    p.add_argument(
        "--record-dir",
        default=None,
        help=f"folder for the Record workspace's .rrd files (default ./{D.RECORD_DIR})",
    )
    p.add_argument("--scene", default=None, help="scene a new page opens (default: the first)")
    p.add_argument(
        "--hand-spec",
        action="append",
        default=[],
        metavar="PATH",
        help="another hand for the Teach workspace: a spec.toml or its folder (repeatable)",
    )
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        app = App(a.data, a.em, a.layout, a.host, a.port, record_dir=a.record_dir, scene=a.scene,
                  hand_specs=a.hand_spec)  # fmt: skip
    except DdgError as exc:
        p.exit(2, f"ddg-viz: {exc}\n")
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        app.stop()


if __name__ == "__main__":
    main()

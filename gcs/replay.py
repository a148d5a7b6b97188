"""``quadlink replay --gcs``: the GCS fed by a replayed log, with the replay's keys.

The GCS listens on a loopback port where a ``Replayer`` sends; one more status line
shows where the replay is (keys: space pause, left/right seek 10 s, +/- speed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.css.query import NoMatches
from textual.widgets import Footer, Static

import gcs.app
from gcs.app import GcsApp, GcsConfig, MainScreen
from quadlink.links import open_connection
from quadlink.logs.replay import SEEK_STEP_S, SPEEDS, Replayer


def make_replay_app(replayer: Replayer, port: int) -> Any:
    """The GCS listening on ``port`` (where ``replayer`` sends), plus the replay keys; the
    replay starts when the app mounts; a status line shows where it is."""

    class ReplayScreen(MainScreen):
        """The GCS's screen with one more line above the footer: where the replay is."""

        def compose(self) -> ComposeResult:
            for widget in super().compose():
                if isinstance(widget, Footer):
                    bar = Static(id="replay-bar")
                    bar.styles.height = 1
                    bar.styles.background = "darkblue"
                    yield bar
                yield widget

    class ReplayApp(GcsApp):
        def __init__(self, config: GcsConfig, connection: Any) -> None:
            super().__init__(config, connection)
            self.main = ReplayScreen()

        CSS_PATH = str(Path(gcs.app.__file__).with_name(GcsApp.CSS_PATH))  # beside gcs.app
        BINDINGS = [
            *GcsApp.BINDINGS,
            Binding("space", "replay_pause", "Pause", priority=True),
            Binding("left", "replay_seek(-1)", "-10 s", priority=True),
            Binding("right", "replay_seek(1)", "+10 s", priority=True),
            Binding("plus,equals_sign", "replay_speed(1)", "Faster", priority=True),
            Binding("minus", "replay_speed(-1)", "Slower", priority=True),
        ]

        # Textual runs every class's on_mount/on_unmount in the MRO: no super() calls.
        def on_mount(self) -> None:
            replayer.start()
            self.set_interval(0.25, self.show_position)

        def on_unmount(self) -> None:
            replayer.stop()

        def show_position(self) -> None:
            state = "paused" if replayer.paused else f"{replayer.speed:g}x"
            self.sub_title = (f"replay {replayer.position_s():.1f} / "
                              f"{replayer.duration_s:.1f} s, {state}")  # fmt: skip
            try:
                self.main.query_one("#replay-bar", Static).update(
                    f" {self.sub_title}   (space pause, \u2190/\u2192 seek 10 s, +/- speed)"
                )
            except NoMatches:
                pass  # not mounted yet, or torn down

        def action_replay_pause(self) -> None:
            replayer.toggle_pause()
            self.show_position()

        def action_replay_seek(self, direction: int) -> None:
            replayer.seek(direction * SEEK_STEP_S)
            self.show_position()

        def action_replay_speed(self, step: int) -> None:
            i = min(range(len(SPEEDS)), key=lambda k: abs(SPEEDS[k] - replayer.speed))
            replayer.set_speed(SPEEDS[min(max(i + step, 0), len(SPEEDS) - 1)])
            self.show_position()

    config = GcsConfig(url=f"udpin:127.0.0.1:{port}")
    conn = open_connection(config.url, source_system=config.own_system_id,
                           source_component=config.own_component_id)  # fmt: skip
    app = ReplayApp(config, conn)
    app.title = "quadlink replay"
    return app

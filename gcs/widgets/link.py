"""Link health and the MAVLink inspector: rates per type, loss, and the last of each message."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, Static

from gcs.model import VehicleModel
from gcs.widgets.dashboard import fmt


class LinkView(Vertical):
    """Summary line, a table of message types, and the highlighted type's last message."""

    def compose(self) -> ComposeResult:
        yield Static(id="link-summary")
        with Horizontal():
            yield DataTable(id="link-types", cursor_type="row", zebra_stripes=True)
            yield Static(id="inspector")

    def on_mount(self) -> None:
        table = self.query_one("#link-types", DataTable)
        table.add_column("message", key="type")
        table.add_column("count", key="count")
        table.add_column("Hz", key="hz")
        table.add_column("age s", key="age")
        self.query_one("#inspector", Static).border_title = "Inspector"

    def show(self, vehicle: VehicleModel | None, now_s: float, extra: str = "") -> None:
        summary = self.query_one("#link-summary", Static)
        if vehicle is None:
            summary.update(f"no vehicle yet {extra}")
            return
        link = vehicle.link
        age = vehicle.heartbeat_age_s(now_s)
        line = Text()
        line.append(f"sys {vehicle.system_id}  ")
        line.append(f"HB {fmt(age, '.1f', ' s')}  ", style="bold red" if age > 3 else "")
        line.append(f"{link.rate_hz:.0f} msg/s  rx {link.received}  lost {link.lost} ")
        line.append(f"({link.loss_pct:.1f} %)", style="red" if link.loss_pct > 1 else "")
        if (period := vehicle.lockstep_period_s) is not None:
            line.append(f"  lockstep {period * 1e3:g} ms", style="bold")
        if extra:
            line.append(f"  {extra}")
        summary.update(line, layout=False)
        table = self.query_one("#link-types", DataTable)
        for kind in sorted(vehicle.types):
            stats = vehicle.types[kind]
            cells = (str(stats.count), f"{stats.rate_hz:.1f}", f"{now_s - stats.last_s:.1f}")
            if kind in table.rows:
                for key, value in zip(("count", "hz", "age"), cells, strict=True):
                    table.update_cell(kind, key, value)
            else:
                table.add_row(kind, *cells, key=kind)
                table.sort("type")
        inspector = self.query_one("#inspector", Static)
        if table.row_count:
            selected = table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value
            selected_stats = vehicle.types.get(selected or "")
            if selected_stats is not None:
                inspector.border_title = f"{selected} (sys {vehicle.system_id})"
                inspector.update(_fields(selected_stats.message()))


def _fields(msg: object) -> Text:
    t = Text()
    try:
        names = msg.get_fieldnames()  # type: ignore[attr-defined]
    except AttributeError:
        return t
    t.append(
        f"from {msg.get_srcSystem()}/{msg.get_srcComponent()} seq {msg.get_seq()}\n",  # type: ignore[attr-defined]
        style="dim",
    )
    for name in names:
        value = getattr(msg, name)
        if isinstance(value, float):
            text = f"{value:.6g}"
        elif isinstance(value, (list, tuple)):
            text = "[" + ", ".join(
                f"{x:.4g}" if isinstance(x, float) else str(x) for x in value[:8]
            )
            text += ", …]" if len(value) > 8 else "]"
        else:
            text = str(value)
        t.append(f"{name} ", style="cyan")
        t.append(f"{text}\n")
    t.rstrip()
    return t

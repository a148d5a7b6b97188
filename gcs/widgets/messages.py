"""STATUSTEXT log with severity colours; appends only what it has not shown yet."""

from __future__ import annotations

import time

from rich.text import Text
from textual.widgets import RichLog

from gcs.model import VehicleModel
from gcs.widgets.dashboard import severity_name, severity_style


class MessagesView(RichLog):
    def __init__(self, **kwargs: object) -> None:
        super().__init__(wrap=True, markup=False, max_lines=2000, **kwargs)  # type: ignore[arg-type]
        self._shown: dict[int, int] = {}
        self._system_id: int | None = None

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        if vehicle is None:
            return
        if vehicle.system_id != self._system_id:
            self.clear()
            self._system_id = vehicle.system_id
            self._shown[vehicle.system_id] = vehicle.status_total - len(vehicle.status_log)
        shown = self._shown.get(vehicle.system_id, 0)
        new = vehicle.status_total - shown
        if new <= 0:
            return
        for line in list(vehicle.status_log)[-min(new, len(vehicle.status_log)) :]:
            wall_s = time.time() - (now_s - line.time_s)
            text = Text()
            text.append(time.strftime("%H:%M:%S ", time.localtime(wall_s)), style="dim")
            text.append(f"{severity_name(line.severity):<9} ", style=severity_style(line.severity))
            text.append(line.text, style=severity_style(line.severity))
            self.write(text)
        self._shown[vehicle.system_id] = vehicle.status_total

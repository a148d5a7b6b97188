"""Widgets of the GCS: each renders part of a VehicleModel it is handed; none owns a link."""

"""The terminal ground station (Textual)."""

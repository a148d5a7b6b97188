"""Thin I/O adapters (sockets, clocks) around the sans-I/O protocol and vehicle cores."""

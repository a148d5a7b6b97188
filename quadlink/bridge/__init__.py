"""MAVLink ⇄ Eclipse Zenoh bridge: ``quadlink bridge`` and ``zenoh:`` client links.

``keys`` (key space, JSON), ``config`` (Zenoh settings) and ``vehicles`` (liveliness
bookkeeping) are pure; ``transport``, ``link`` and ``bench`` do the I/O. See docs/zenoh.md.
"""

"""The read-only live map: an aiohttp server in the daemon's event loop (``server``), fed once per
cycle by a ``Service`` observer (``hub``) with a JSON view of the cycle (``view``), pushed to the
page (``static/``) as server-sent events.

A service-side adapter: it may import the service and planning types; nothing in the planning
core, the service or the sim imports it.
"""

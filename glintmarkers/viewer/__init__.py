"""The live viewer behind ``glint-markers view``: see what the detector sees, in a browser.

:class:`~glintmarkers.viewer.session.ViewerSession` runs the detector over a source in a thread
and keeps the latest frames; :class:`~glintmarkers.viewer.server.ViewerServer` (the standard
library's HTTP server) serves the page, a Server-Sent Events stream of per-frame results and
the frames as JPEG; :mod:`~glintmarkers.viewer.diagnostics` measures the rig-setup figures
(glint peaks against saturation, pupil contrast, per-marker resolvability).
"""

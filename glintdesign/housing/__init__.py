"""3D-printable housings for GlintMarkers: backing plates, tiles, pucks and window frames.

Modules, lightest first (only :mod:`.solids`, :mod:`.build` and :mod:`.export` import build123d,
which takes seconds to load):

- :mod:`.options`: :class:`~.options.HousingOptions`, mounting and style choices.
- :mod:`.geometry`: the designed plate and window frame as plain numbers.
- :mod:`.tiling`: fitting the printer bed (tiles with alignment pins, or pucks).
- :mod:`.plan`: :func:`~.plan.plan_housing`, which parts a housing is printed as.
- :mod:`.label`: the debossed label's glyphs as polygons (bundled Vera font).
- :mod:`.render`: a shaded PNG preview of a mesh (numpy + OpenCV).
- :mod:`.solids`: the build123d solids of those designs.
- :mod:`.build`: :func:`~.build.build_housing`, plan and solids in one call.
- :mod:`.export`: STL, 3MF and STEP writers.
"""

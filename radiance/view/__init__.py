"""The live viewer (viser, in the browser): a fitted run, or a fit in progress, drawn by Dr.Jit behind its
cameras, sparse points and box; small frames while the camera moves, full-size ones once it rests.

``viewer`` (the server, and when frames are drawn and sent), ``frames`` (browser cameras as Cameras, and which
frame is due), ``capture`` (frustums with photos, points, box), ``serve`` (``radiance view``: checkpoints
with a slider) and ``live`` (``radiance fit --view``: the fit's step hook). Import after
radiance.backend.use_variant: serve and live load Dr.Jit.
"""

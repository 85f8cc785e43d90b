"""Studies: scripts that run the whole pipeline (teach, build-db, replay) to measure something.

They sit above every stage, so no library module imports them: ``textured`` (A–D on the textured
world with ideal and image features) and ``precision`` (ground-truth precision of image matches).
"""

"""Terrain for training, evaluation and the mock: a table of tile types (terms.py), their settings and the tools'
`--terrain` specs (config.py), the tiles laid out in one height grid (layout.py) and that grid as the floor of a
MuJoCo model (mjcf.py, the one module here that imports MuJoCo). Nothing here imports torch."""

SPEC_HELP = ("flat, rough:H (bumps up to H m), slope:DEG (pyramids up and down), steps:H (stairs up and down, "
             "H m), blocks:H (0.4 m blocks up to H m), or a YAML file with a terrain table")  # the tools' --terrain

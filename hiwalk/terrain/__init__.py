"""Terrain for training, evaluation and the mock: a table of tile types (terms.py), their settings and the tools'
`--terrain` specs (config.py), the tiles laid out in one height grid (layout.py) and that grid as the floor of a
MuJoCo model (mjcf.py, the one module here that imports MuJoCo). Nothing here imports torch."""

"""The poses the mock robot can start in, apart from the simulation so that hiwalk-mock's --help lists them
without loading MuJoCo."""

INITIAL_POSES = ("standing", "hanging")
HANGING_HEIGHT = 1.0  # m, pelvis height of the hanging robot: the feet clear the floor

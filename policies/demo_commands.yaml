# The README's main job: one minute of walking on the mock. Each row's command (vx, vy in m/s, wz in rad/s,
# base frame) holds from its time (seconds since walking started) until the next row. A zero command is a
# stand-still: the policy stops stepping and stands on both feet until the next command.
- {time: 0.0,  vx: 0.4, vy: 0.0,  wz: 0.0}    # forward
- {time: 12.0, vx: 0.2, vy: 0.0,  wz: 0.5}    # turn left while walking
- {time: 22.0, vx: 0.0, vy: 0.0,  wz: 0.0}    # stand still
- {time: 28.0, vx: 0.0, vy: 0.2,  wz: 0.0}    # sideways, left
- {time: 36.0, vx: 0.0, vy: -0.2, wz: 0.0}    # sideways, right
- {time: 44.0, vx: 0.3, vy: 0.0,  wz: -0.4}   # turn right
- {time: 52.0, vx: 0.0, vy: 0.0,  wz: 0.0}    # stop and stand

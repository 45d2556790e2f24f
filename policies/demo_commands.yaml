# The README's main job: one minute of walking on the mock. Each row's command (vx, vy in m/s, wz in rad/s,
# base frame) holds from its time (seconds since walking started) until the next row.
- {time: 0.0,  vx: 0.4, vy: 0.0,  wz: 0.0}    # forward
- {time: 15.0, vx: 0.2, vy: 0.0,  wz: 0.5}    # turn left while walking
- {time: 27.0, vx: 0.0, vy: 0.2,  wz: 0.0}    # sideways
- {time: 39.0, vx: 0.3, vy: 0.0,  wz: -0.4}   # turn right
- {time: 51.0, vx: 0.0, vy: 0.0,  wz: 0.0}    # stop, stepping in place

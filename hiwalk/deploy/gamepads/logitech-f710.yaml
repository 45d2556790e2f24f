# Logitech F710 in XInput mode (the switch on the pad's front edge at X; the Linux xpad driver), laid out like
# HighTorque's sim2real stack: LT+RT+START stands the robot up, LT+RT+LB walks, LB is held while walking.
# Codes are the kernel's input event names (`evtest /dev/input/eventN` lists a pad's); ranges are the raw values
# each axis reports (the device's own ranges replace them when the pad is opened).
name: Logitech F710 (XInput mode)
axes:  # command axis <- stick: pushed up / left / turned left is positive, so up (negative raw) is inverted
  vx: {code: ABS_Y, range: [-32768, 32767], invert: true}  # left stick up/down
  vy: {code: ABS_X, range: [-32768, 32767], invert: true}  # left stick left/right
  wz: {code: ABS_RX, range: [-32768, 32767], invert: true}  # right stick left/right
buttons:  # name <- a key, or an axis pressed past a fraction of its range (the triggers)
  LT: {axis: ABS_Z, range: [0, 255], above: 0.5}
  RT: {axis: ABS_RZ, range: [0, 255], above: 0.5}
  LB: {key: BTN_TL}
  RB: {key: BTN_TR}
  A: {key: BTN_SOUTH}
  B: {key: BTN_EAST}
  BACK: {key: BTN_SELECT}
  START: {key: BTN_START}
chords:  # buttons held together; the last one pressed fires the chord
  stand: [LT, RT, START]
  walk: [LT, RT, LB]
  rest: [LT, RT, A]
  release: [LT, RT, BACK]
deadman: LB  # held while walking; let go: a standing stop
estop: B  # DAMP at once, in every state
dead_zone: 0.1  # of a stick's half range
max_rate: {vx: 1.0, vy: 1.0, wz: 2.0}  # m/s/s, m/s/s, rad/s/s
timeout_s: 0.5  # no word from the pad this long: it is gone

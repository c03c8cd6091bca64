# An asymmetric 4 x 6 board (3 cm pitch, 1 kHz) with a 400 Hz marker at (0, 5).
board:
  rows: 4
  cols: 6
  spacing_m: 0.03
  blink_hz: 1000
  marker: {row: 0, col: 5, blink_hz: 400}

# A 5 x 5 LED board, 5 cm pitch, blinking at 1 kHz, with the corner LED (0, 0) blinking at
# 500 Hz as an orientation marker so the grid order is unambiguous in both cameras.
board:
  rows: 5
  cols: 5
  spacing_m: 0.05
  blink_hz: 1000
  marker: {row: 0, col: 0, blink_hz: 500}
  led_radius_m: 0.0025
  duty: 0.5

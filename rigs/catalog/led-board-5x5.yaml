# The paper's board (as in rpg_dvs_calibration): 5 x 5 LEDs, 5 cm pitch, 1 kHz, no marker.
board:
  rows: 5
  cols: 5
  spacing_m: 0.05
  blink_hz: 1000

# A checkerboard shown on a flickering screen: 9 x 5 squares of 55 mm, so 8 x 4 inner corners
# (the board of the real DVS128 set in ../shared/realdata/dvs128-checkerboard/). Only its white
# squares make events.
board:
  type: checkerboard
  rows: 4
  cols: 8
  square_m: 0.055
  flicker_hz: 30

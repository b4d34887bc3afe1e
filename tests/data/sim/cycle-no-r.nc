; EXPECT 3: canned cycle with no R
G0 X0 Y0 Z5
G81 X1 Y1 Z-1 F10
M2

; EXPECT 4: G28/G53 with a tilted work plane active
G21 G90
G68.2 X0 Y0 Z0 I0 J90 K0
G53 G0 Z0
M30

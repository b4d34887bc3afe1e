; EXPECT 3: differs from the radius to its start
G0 X0 Y0
G2 X10 Y0 I1 J0 F100
M2

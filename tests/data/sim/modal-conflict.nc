; EXPECT 3: G0 and G1 on one line are in the same modal group
G21 G90
G0 G1 X1
M2

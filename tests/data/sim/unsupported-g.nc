; EXPECT 3: G41 is not supported
G21
G41 X1
M2
